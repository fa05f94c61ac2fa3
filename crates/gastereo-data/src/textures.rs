//! Surface textures for synthetic scenes: the free images of `assets/textures/` (embedded, so the
//! generator works from any directory) and procedural patterns.

use gastereo_core::SeededRng;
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

/// (x, y) turned by the angle whose cosine and sine are given.
pub(crate) fn rotate(x: f32, y: f32, cos: f32, sin: f32) -> (f32, f32) {
    (x * cos + y * sin, -x * sin + y * cos)
}

#[derive(Clone, Debug)]
pub(crate) enum Pattern {
    Image { index: usize, scale: f32, cos: f32, sin: f32, ox: f32, oy: f32 },
    Noise { freq: f32, octaves: u32, seed: u32 },
    Stripes { freq: f32, cos: f32, sin: f32 },
    Checker { size: f32, cos: f32, sin: f32 },
    Flat,
}

/// A pattern between two colours (image textures keep their own colours, tinted).
#[derive(Clone, Debug)]
pub(crate) struct Texture {
    pub(crate) pattern: Pattern,
    pub(crate) a: [f32; 3],
    pub(crate) b: [f32; 3],
}

impl Texture {
    pub(crate) fn color(&self, x: f32, y: f32, images: &[Image]) -> [f32; 3] {
        let t = match &self.pattern {
            Pattern::Image { index, scale, cos, sin, ox, oy } => {
                let (u, v) = rotate(x, y, *cos, *sin);
                let c = images[*index].sample(u * scale + ox, v * scale + oy);
                return [0, 1, 2].map(|k| c[k] * self.a[k] * 2.0);
            }
            Pattern::Noise { freq, octaves, seed } => fbm(x * freq, y * freq, *octaves, *seed),
            Pattern::Stripes { freq, cos, sin } => 0.5 + 0.5 * (rotate(x, y, *cos, *sin).0 * freq).sin(),
            Pattern::Checker { size, cos, sin } => {
                let (u, v) = rotate(x, y, *cos, *sin);
                (((u / size).floor() + (v / size).floor()) as i64).rem_euclid(2) as f32
            }
            Pattern::Flat => 0.0,
        };
        [0, 1, 2].map(|k| self.a[k] * (1.0 - t) + self.b[k] * t)
    }
}

fn hash(x: i32, y: i32, seed: u32) -> f32 {
    let mut h =
        (x as u32).wrapping_mul(0x8da6_b343) ^ (y as u32).wrapping_mul(0xd816_3841) ^ seed.wrapping_mul(0xcb1a_b31f);
    h ^= h >> 13;
    h = h.wrapping_mul(0x5bd1_e995);
    h ^= h >> 15;
    (h & 0xffff) as f32 / 65535.0
}

/// Value noise, smoothly interpolated, summed over octaves; in [0, 1].
fn fbm(x: f32, y: f32, octaves: u32, seed: u32) -> f32 {
    let (mut sum, mut amp, mut norm, mut f) = (0.0, 1.0, 0.0, 1.0);
    for o in 0..octaves {
        let (px, py) = (x * f, y * f);
        let (ix, iy) = (px.floor() as i32, py.floor() as i32);
        let (fx, fy) = (px - ix as f32, py - iy as f32);
        let s = |t: f32| t * t * (3.0 - 2.0 * t);
        let (sx, sy) = (s(fx), s(fy));
        let seed = seed.wrapping_add(o * 101);
        let top = hash(ix, iy, seed) * (1.0 - sx) + hash(ix + 1, iy, seed) * sx;
        let bottom = hash(ix, iy + 1, seed) * (1.0 - sx) + hash(ix + 1, iy + 1, seed) * sx;
        sum += amp * (top * (1.0 - sy) + bottom * sy);
        norm += amp;
        amp *= 0.5;
        f *= 2.0;
    }
    sum / norm
}

fn random_color(rng: &mut SeededRng) -> [f32; 3] {
    let base = rng.between(0.05, 0.95);
    [0, 1, 2].map(|_| (base + rng.between(-0.25, 0.25)).clamp(0.0, 1.0))
}

pub(crate) fn random_texture(rng: &mut SeededRng, size: f32) -> Texture {
    let angle = rng.between(0.0, std::f32::consts::TAU);
    let (cos, sin) = (angle.cos(), angle.sin());
    let n_images = images().len();
    let pattern = match rng.usize(0..=9) {
        0..=3 => Pattern::Image {
            index: rng.usize(0..=n_images - 1),
            scale: rng.between(0.3, 2.5),
            cos,
            sin,
            ox: rng.between(0.0, 1000.0),
            oy: rng.between(0.0, 1000.0),
        },
        4..=6 => {
            Pattern::Noise { freq: rng.between(0.02, 0.5), octaves: rng.usize(1..=5) as u32, seed: rng.u64() as u32 }
        }
        7 => Pattern::Stripes { freq: rng.between(0.2, 2.0), cos, sin },
        8 => Pattern::Checker { size: rng.between(2.0, size.max(3.0) / 4.0), cos, sin },
        _ => Pattern::Flat,
    };
    let (a, mut b) = (random_color(rng), random_color(rng));
    if matches!(pattern, Pattern::Image { .. }) {
        // A tint around grey: the image's own colours, lighter or darker.
        let gain = rng.between(0.6, 1.4) * 0.5;
        b = [0, 1, 2].map(|k| gain * (0.8 + 0.4 * a[k]));
        return Texture { pattern, a: b, b };
    }
    Texture { pattern, a, b }
}

/// What backgrounds and floors wear: a photograph or fine multi-octave noise, never a flat,
/// striped or checked surface. Those cover most of a scene, and a scene that cannot be matched
/// teaches nothing (`reference/synthetic-stereo.md`: too-ambiguous samples hurt).
pub(crate) fn random_background_texture(rng: &mut SeededRng, size: f32) -> Texture {
    loop {
        let t = random_texture(rng, size);
        match t.pattern {
            Pattern::Image { .. } => return t,
            Pattern::Noise { freq, octaves, seed } if freq >= 0.08 => {
                return Texture { pattern: Pattern::Noise { freq, octaves: octaves.max(3), seed }, ..t }
            }
            _ => {}
        }
    }
}
