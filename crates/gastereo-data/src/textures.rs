//! Surface textures for synthetic scenes: the free images of `assets/textures/` (embedded, so the
//! generator works from any directory) and procedural patterns.

use std::sync::OnceLock;

/// The images of `assets/textures/` (see its README for sources and licences).
const IMAGES: [&[u8]; 14] = [
    include_bytes!("../../../assets/textures/astronaut.png"),
    include_bytes!("../../../assets/textures/brick.png"),
    include_bytes!("../../../assets/textures/camera.png"),
    include_bytes!("../../../assets/textures/cell.png"),
    include_bytes!("../../../assets/textures/chelsea.png"),
    include_bytes!("../../../assets/textures/coffee.png"),
    include_bytes!("../../../assets/textures/coins.png"),
    include_bytes!("../../../assets/textures/grass.png"),
    include_bytes!("../../../assets/textures/gravel.png"),
    include_bytes!("../../../assets/textures/hubble_deep_field.jpg"),
    include_bytes!("../../../assets/textures/ihc.png"),
    include_bytes!("../../../assets/textures/retina.jpg"),
    include_bytes!("../../../assets/textures/rocket.jpg"),
    include_bytes!("../../../assets/textures/text.png"),
];

/// A decoded image: RGB planes in [0, 1].
pub struct Image {
    pub width: usize,
    pub height: usize,
    pub rgb: Vec<[f32; 3]>,
}

impl Image {
    /// Bilinear sample at (x, y) pixels, mirrored at the borders.
    pub fn sample(&self, x: f32, y: f32) -> [f32; 3] {
        let mirror = |v: f32, n: usize| {
            let period = 2.0 * n as f32;
            let m = v.rem_euclid(period);
            if m < n as f32 {
                m
            } else {
                period - m - 1e-3
            }
        };
        let (x, y) = (mirror(x, self.width), mirror(y, self.height));
        let (x0, y0) = (x.floor() as usize, y.floor() as usize);
        let (x1, y1) = ((x0 + 1).min(self.width - 1), (y0 + 1).min(self.height - 1));
        let (fx, fy) = (x - x0 as f32, y - y0 as f32);
        let px = |x: usize, y: usize| self.rgb[y.min(self.height - 1) * self.width + x.min(self.width - 1)];
        let mut out = [0.0; 3];
        for (c, o) in out.iter_mut().enumerate() {
            let top = px(x0, y0)[c] * (1.0 - fx) + px(x1, y0)[c] * fx;
            let bottom = px(x0, y1)[c] * (1.0 - fx) + px(x1, y1)[c] * fx;
            *o = top * (1.0 - fy) + bottom * fy;
        }
        out
    }
}

/// Every embedded image, decoded once.
pub fn images() -> &'static [Image] {
    static DECODED: OnceLock<Vec<Image>> = OnceLock::new();
    DECODED.get_or_init(|| {
        IMAGES
            .iter()
            .map(|bytes| {
                let img = image::load_from_memory(bytes).expect("the embedded textures decode").to_rgb32f();
                let (width, height) = (img.width() as usize, img.height() as usize);
                Image { width, height, rgb: img.pixels().map(|p| [p[0], p[1], p[2]]).collect() }
            })
            .collect()
    })
}
