//! The self-supervised loss of `gastereo adapt`, computed on the host from the inference head's
//! disparity D (N, H, W) and the pair's views in [0, 1] (N, 3, H, W), with its gradient in D (the
//! graph's backward takes it from there, see `gastereo_train::autodiff::with_given_gradient`).
//! The terms average over the pixels marked as counted (a crop's, within the whole rows of its
//! pair, so that a pixel whose match lies outside the crop still finds it):
//!
//! - **photometric**: the left view against the right one warped by D (the `warp` op of the
//!   reference backend, forward and backward), `α (1 − SSIM) / 2 + (1 − α) |L − W|` averaged over
//!   the channels (Monodepth's, α = 0.85; SSIM over 3 × 3 windows of the reflection-padded images,
//!   C1 = 0.01², C2 = 0.03², unclamped), averaged over the counted pixels that see the right view: the
//!   sample `w − D` inside the row, and not occluded (a pixel is occluded where one to its right
//!   lands at least a pixel further left in the right view: `min_{x' > x} (x' − D(x')) ≤ x − D(x) − 1`).
//!   The mask is a constant of the step, as a detached tensor is to PyTorch.
//! - **smoothness**, edge-aware: `|∂D| · exp(−β · mean_c |∂L|)`, averaged along x and along y
//!   and summed (the two means of Monodepth's), over the neighbours both counted, on D in pixels.
//! - **anchor**: smooth L1 (β 1, as the supervised loss) between D and the starting model's
//!   disparity over the pixels where that model was confident, averaged over them.

use gastereo_core::{Error, Result, Tensor};
use gastereo_ref::warp::{warp, warp_backward};

/// Each term's weight in the loss, and the shape of the photometric and smoothness terms.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Weights {
    pub photometric: f64,
    pub smoothness: f64,
    pub anchor: f64,
    /// The SSIM share of the photometric term (the rest is L1).
    pub ssim: f64,
    /// How fast the smoothness weight falls with the left view's gradient.
    pub edge: f64,
}

impl Default for Weights {
    fn default() -> Self {
        Weights { photometric: 1.0, smoothness: 0.002, anchor: 0.02, ssim: 0.85, edge: 10.0 }
    }
}

/// The starting model's disparity (N, H, W) and where it is trusted (1) or not (0).
#[derive(Clone, Debug)]
pub struct Anchor {
    pub disparity: Tensor,
    pub mask: Tensor,
}

/// A batch's loss: each term unweighted, the weighted total and its gradient in D.
#[derive(Clone, Debug)]
pub struct Loss {
    pub photometric: f64,
    pub smoothness: f64,
    pub anchor: f64,
    pub total: f64,
    pub gradient: Tensor,
}

/// The loss of disparity `disp` for views `left`, `right` and `anchor` over the pixels `counted`
/// marks (1; N, H, W), with its gradient.
pub fn loss(
    left: &Tensor,
    right: &Tensor,
    disp: &Tensor,
    counted: &Tensor,
    anchor: &Anchor,
    w: &Weights,
) -> Result<Loss> {
    let [n, c, h, wd] = left.shape() else {
        return Err(Error::shape("adapt loss", format!("views must be N, 3, H, W; got {:?}", left.shape())));
    };
    let (n, c, h, wd) = (*n, *c, *h, *wd);
    for (what, t, shape) in [
        ("right view", right, vec![n, c, h, wd]),
        ("disparity", disp, vec![n, h, wd]),
        ("counted pixels", counted, vec![n, h, wd]),
        ("anchor disparity", &anchor.disparity, vec![n, h, wd]),
        ("anchor mask", &anchor.mask, vec![n, h, wd]),
    ] {
        gastereo_core::shapes::same_shape("adapt loss", what, t.shape(), &shape)?;
    }
    let counted: Vec<bool> = counted.data().iter().map(|&c| c > 0.5).collect();
    let (photometric, g_photo) = photometric(left, right, disp, &counted, w.ssim)?;
    let (smoothness, g_smooth) = smoothness(left, disp, &counted, w.edge);
    let (anchored, g_anchor) = anchor_term(disp, anchor);
    let mut gradient = Tensor::zeros(disp.shape());
    for (i, g) in gradient.data_mut().iter_mut().enumerate() {
        *g = (w.photometric * g_photo[i] + w.smoothness * g_smooth[i] + w.anchor * g_anchor[i]) as f32;
    }
    let total = w.photometric * photometric + w.smoothness * smoothness + w.anchor * anchored;
    Ok(Loss { photometric, smoothness, anchor: anchored, total, gradient })
}

/// 1 where pixel (n, y, x) sees the right view: its sample inside the row and not occluded.
pub fn visible(disp: &Tensor) -> Vec<bool> {
    let (n, h, w) = (disp.dim(0), disp.dim(1), disp.dim(2));
    let d = disp.data();
    let mut out = vec![false; n * h * w];
    for row in 0..n * h {
        // The smallest landing position of the pixels to the right of the one looked at.
        let mut right_most = f64::INFINITY;
        for x in (0..w).rev() {
            let p = row * w + x;
            let s = x as f64 - d[p] as f64;
            let inside = s >= 0.0 && s <= (w - 1) as f64;
            out[p] = inside && right_most > s - 1.0;
            right_most = right_most.min(s);
        }
    }
    out
}

/// 3 × 3 reflection-padded neighbours of `i` in `0..len` (PyTorch's `ReflectionPad2d(1)`).
fn reflect(i: isize, len: usize) -> usize {
    let last = len as isize - 1;
    if len == 1 {
        return 0;
    }
    let r = if i < 0 {
        -i
    } else if i > last {
        2 * last - i
    } else {
        i
    };
    r as usize
}

/// The photometric term and its gradient in D.
fn photometric(left: &Tensor, right: &Tensor, disp: &Tensor, counted: &[bool], alpha: f64) -> Result<(f64, Vec<f64>)> {
    let (n, c, h, w) = (left.dim(0), left.dim(1), left.dim(2), left.dim(3));
    let warped = warp(right, disp)?;
    let vis: Vec<bool> = visible(disp).iter().zip(counted).map(|(&v, &c)| v && c).collect();
    let count = vis.iter().filter(|&&v| v).count();
    if count == 0 {
        return Ok((0.0, vec![0.0; n * h * w]));
    }
    let (c1, c2) = (0.01f64.powi(2), 0.03f64.powi(2));
    let (x, y) = (left.data(), warped.data());
    let mut gy = vec![0.0f64; y.len()];
    let mut total = 0.0;
    for b in 0..n {
        for ch in 0..c {
            let plane = (b * c + ch) * h * w;
            let at = |v: &[f32], r: isize, col: isize| v[plane + reflect(r, h) * w + reflect(col, w)] as f64;
            for r in 0..h {
                for col in 0..w {
                    let p = (b * h + r) * w + col;
                    if !vis[p] {
                        continue;
                    }
                    let (mut mx, mut my, mut xx, mut yy, mut xy) = (0.0, 0.0, 0.0, 0.0, 0.0);
                    for dr in -1..=1 {
                        for dc in -1..=1 {
                            let (a, e) =
                                (at(x, r as isize + dr, col as isize + dc), at(y, r as isize + dr, col as isize + dc));
                            mx += a;
                            my += e;
                            xx += a * a;
                            yy += e * e;
                            xy += a * e;
                        }
                    }
                    let (mx, my) = (mx / 9.0, my / 9.0);
                    let (sx, sy, sxy) = (xx / 9.0 - mx * mx, yy / 9.0 - my * my, xy / 9.0 - mx * my);
                    let (n1, n2) = (2.0 * mx * my + c1, 2.0 * sxy + c2);
                    let (d1, d2) = (mx * mx + my * my + c1, sx + sy + c2);
                    let ssim = n1 * n2 / (d1 * d2);
                    let i = plane + r * w + col;
                    let diff = x[i] as f64 - y[i] as f64;
                    total += alpha * (1.0 - ssim) / 2.0 + (1.0 - alpha) * diff.abs();
                    // d/dy of each pixel's share: its L1 at itself, its SSIM through the window's
                    // means E[y], E[y²] and E[xy].
                    let k = 1.0 / (c as f64 * count as f64);
                    gy[i] -= k * (1.0 - alpha) * diff.signum();
                    let ds = -k * alpha / 2.0;
                    let d_e = ssim * (2.0 * mx / n1 - 2.0 * mx / n2 - 2.0 * my / d1 + 2.0 * my / d2);
                    let (d_f, d_g) = (-ssim / d2, 2.0 * ssim / n2);
                    for dr in -1..=1 {
                        for dc in -1..=1 {
                            let q = plane + reflect(r as isize + dr, h) * w + reflect(col as isize + dc, w);
                            let (xq, yq) = (x[q] as f64, y[q] as f64);
                            gy[q] += ds * (d_e + d_f * 2.0 * yq + d_g * xq) / 9.0;
                        }
                    }
                }
            }
        }
    }
    let gy = Tensor::from_vec(warped.shape(), gy.into_iter().map(|v| v as f32).collect());
    let (_, gd) = warp_backward(right, disp, &gy)?;
    Ok((total / (c as f64 * count as f64), gd.data().iter().map(|&v| v as f64).collect()))
}

/// The edge-aware smoothness term and its gradient in D.
fn smoothness(left: &Tensor, disp: &Tensor, counted: &[bool], beta: f64) -> (f64, Vec<f64>) {
    let (n, c, h, w) = (left.dim(0), left.dim(1), left.dim(2), left.dim(3));
    let (img, d) = (left.data(), disp.data());
    let mut grad = vec![0.0f64; d.len()];
    let mut total = 0.0;
    // Along x (step 1) then along y (step w): each the mean over the pairs of counted neighbours.
    for step in [1, w] {
        let pair = |b: usize, r: usize, col: usize| {
            let inside = if step == 1 { col + 1 < w } else { r + 1 < h };
            let p = (b * h + r) * w + col;
            (inside && counted[p] && counted[p + step]).then_some(p)
        };
        let pairs = (0..n * h * w).filter(|&i| pair(i / (h * w), i / w % h, i % w).is_some()).count();
        if pairs == 0 {
            continue;
        }
        let mut sum = 0.0;
        for b in 0..n {
            for r in 0..h {
                for col in 0..w {
                    let Some(p) = pair(b, r, col) else { continue };
                    let edge = (0..c)
                        .map(|ch| {
                            let i = (b * c + ch) * h * w + r * w + col;
                            (img[i + step] as f64 - img[i] as f64).abs()
                        })
                        .sum::<f64>()
                        / c as f64;
                    let weight = (-beta * edge).exp() / pairs as f64;
                    let diff = d[p + step] as f64 - d[p] as f64;
                    sum += weight * diff.abs();
                    grad[p + step] += weight * diff.signum();
                    grad[p] -= weight * diff.signum();
                }
            }
        }
        total += sum;
    }
    (total, grad)
}

/// The anchor term and its gradient in D.
fn anchor_term(disp: &Tensor, anchor: &Anchor) -> (f64, Vec<f64>) {
    let (d, a, m) = (disp.data(), anchor.disparity.data(), anchor.mask.data());
    let count = m.iter().filter(|&&v| v > 0.5).count();
    let mut grad = vec![0.0f64; d.len()];
    if count == 0 {
        return (0.0, grad);
    }
    let mut total = 0.0;
    for i in 0..d.len() {
        if m[i] > 0.5 {
            let e = d[i] as f64 - a[i] as f64;
            total += if e.abs() < 1.0 { 0.5 * e * e } else { e.abs() - 0.5 };
            grad[i] = e.clamp(-1.0, 1.0) / count as f64;
        }
    }
    (total / count as f64, grad)
}
