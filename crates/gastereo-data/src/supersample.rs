//! Both views of a scene, each pixel the mean of 2×2 samples: what the layered and the 3D scenes
//! share.

/// RGB planes (`height × width`) of the left and the right view; `sample(x, y)` gives both views'
/// colours at image point (x, y).
pub(crate) fn both_views(
    height: usize,
    width: usize,
    mut sample: impl FnMut(f32, f32) -> ([f32; 3], [f32; 3]),
) -> (Vec<f32>, Vec<f32>) {
    let hw = height * width;
    let (mut left, mut right) = (vec![0.0; 3 * hw], vec![0.0; 3 * hw]);
    for y in 0..height {
        for x in 0..width {
            let (mut cl, mut cr) = ([0.0f32; 3], [0.0f32; 3]);
            for (ox, oy) in [(0.25, 0.25), (0.75, 0.25), (0.25, 0.75), (0.75, 0.75)] {
                let (a, b) = sample(x as f32 + ox, y as f32 + oy);
                for k in 0..3 {
                    cl[k] += a[k] / 4.0;
                    cr[k] += b[k] / 4.0;
                }
            }
            for k in 0..3 {
                left[k * hw + y * width + x] = cl[k];
                right[k * hw + y * width + x] = cr[k];
            }
        }
    }
    (left, right)
}
