//! Synthetic rectified stereo scenes with exact ground truth, unlimited and deterministic by seed.
//!
//! A scene is a textured background surface, sometimes a floor, and 6–24 foreground objects
//! (ellipses, slender ellipses, star-shaped polygons, thin bars), each on its own smooth surface
//! `d(x, y) = d0 + gx·(x − cx) + gy·(y − cy) + k·r²` in disparity, with the texture fixed to the
//! surface; each scene draws its own largest disparity, between a quarter and all of the range.
//! The left view shows at each pixel the layer of largest disparity covering it; the right view
//! finds, for each pixel `xr`, the left positions `x = xr + d(x, y)` of every layer (a quadratic,
//! solved exactly) and shows the nearest, so occlusions are correct in both views. Colours are
//! averaged over 2×2 samples; the ground truth is the disparity at the pixel centre. Then
//! photometric changes that differ between the views: gain, gamma, noise, and sometimes dark
//! scenes and a right-image eraser (what `reference/synthetic-stereo.md` found to carry synthetic
//! training to real pairs).

use crate::sample::Sample;
use crate::textures::{images, random_background_texture, random_texture, rotate, Texture};
use crate::{camera, solid};
use gastereo_core::SeededRng;
use gastereo_io::images::RgbImage;

#[derive(Clone, Debug)]
enum Shape {
    Everywhere,
    /// Everything below a row: a floor or a table top meeting the background.
    Below {
        y0: f32,
    },
    Ellipse {
        cx: f32,
        cy: f32,
        rx: f32,
        ry: f32,
        cos: f32,
        sin: f32,
    },
    /// Star-convex: the radius at each of its angles, linearly interpolated.
    Polygon {
        cx: f32,
        cy: f32,
        radii: Vec<f32>,
    },
    Bar {
        cx: f32,
        cy: f32,
        half_len: f32,
        half_thick: f32,
        cos: f32,
        sin: f32,
    },
}

impl Shape {
    /// (x0, y0, x1, y1) around the shape.
    fn bounds(&self) -> (f32, f32, f32, f32) {
        let around = |cx: f32, cy: f32, r: f32| (cx - r, cy - r, cx + r, cy + r);
        match self {
            Shape::Everywhere => (f32::NEG_INFINITY, f32::NEG_INFINITY, f32::INFINITY, f32::INFINITY),
            Shape::Below { y0 } => (f32::NEG_INFINITY, *y0, f32::INFINITY, f32::INFINITY),
            Shape::Ellipse { cx, cy, rx, ry, .. } => around(*cx, *cy, rx.max(*ry)),
            Shape::Polygon { cx, cy, radii } => around(*cx, *cy, radii.iter().fold(0.0, |m, &r| m.max(r))),
            Shape::Bar { cx, cy, half_len, half_thick, .. } => around(*cx, *cy, half_len + half_thick),
        }
    }

    /// The shape `f` times as large about its centre; a bar keeps its thickness.
    fn scaled(self, f: f32) -> Shape {
        match self {
            Shape::Ellipse { cx, cy, rx, ry, cos, sin } => Shape::Ellipse { cx, cy, rx: rx * f, ry: ry * f, cos, sin },
            Shape::Polygon { cx, cy, radii } => Shape::Polygon { cx, cy, radii: radii.iter().map(|r| r * f).collect() },
            Shape::Bar { cx, cy, half_len, half_thick, cos, sin } => {
                Shape::Bar { cx, cy, half_len: half_len * f, half_thick, cos, sin }
            }
            other => other,
        }
    }

    fn contains(&self, x: f32, y: f32) -> bool {
        match self {
            Shape::Everywhere => true,
            Shape::Below { y0 } => y >= *y0,
            Shape::Ellipse { cx, cy, rx, ry, cos, sin } => {
                let (u, v) = rotate(x - cx, y - cy, *cos, *sin);
                (u / rx).powi(2) + (v / ry).powi(2) <= 1.0
            }
            Shape::Polygon { cx, cy, radii } => {
                let (dx, dy) = (x - cx, y - cy);
                let t = (dy.atan2(dx) / std::f32::consts::TAU).rem_euclid(1.0) * radii.len() as f32;
                let (i, f) = (t.floor() as usize % radii.len(), t.fract());
                let r = radii[i] * (1.0 - f) + radii[(i + 1) % radii.len()] * f;
                dx * dx + dy * dy <= r * r
            }
            Shape::Bar { cx, cy, half_len, half_thick, cos, sin } => {
                let (u, v) = rotate(x - cx, y - cy, *cos, *sin);
                u.abs() <= *half_len && v.abs() <= *half_thick
            }
        }
    }
}

/// Disparity as a smooth function of the left-image position.
#[derive(Clone, Copy, Debug)]
struct Surface {
    d0: f32,
    gx: f32,
    gy: f32,
    curve: f32,
    cx: f32,
    cy: f32,
    max: f32,
}

impl Surface {
    fn at(&self, x: f32, y: f32) -> f32 {
        let (dx, dy) = (x - self.cx, y - self.cy);
        self.unclamped(dx, dy).clamp(0.0, self.max)
    }

    /// Slants and curvature `k` times as steep: a surface at disparity d turning by an angle θ
    /// changes by d·tan θ / f per pixel, so far surfaces look flatter than near ones.
    fn steepened(self, k: f32) -> Surface {
        Surface { gx: self.gx * k, gy: self.gy * k, curve: self.curve * k, ..self }
    }

    fn unclamped(&self, dx: f32, dy: f32) -> f32 {
        self.d0 + self.gx * dx + self.gy * dy + self.curve * (dx * dx + dy * dy)
    }

    /// Every left position x on row y that the right view's column xr sees on this surface:
    /// x − xr = d(x, y), solved exactly (a quadratic in x), and where the disparity is clamped,
    /// x = xr (at 0) and x = xr + max.
    fn seen_from(&self, xr: f32, y: f32) -> [f32; 4] {
        let dy = y - self.cy;
        // With u = x − cx: k·u² + (gx − 1)·u + (d(cx, y) + xr − cx) = 0.
        let (a, b, c) = (self.curve, self.gx - 1.0, self.unclamped(0.0, dy) + xr - self.cx);
        let roots = if a.abs() < 1e-9 {
            [-c / b, f32::NAN]
        } else {
            let disc = b * b - 4.0 * a * c;
            let r = disc.max(0.0).sqrt();
            let q = -0.5 * (b + b.signum() * r);
            if disc < 0.0 {
                [f32::NAN; 2]
            } else {
                [q / a, c / q]
            }
        };
        let on = |x: f32, lo: f32, hi: f32| {
            let d = self.unclamped(x - self.cx, dy);
            if (lo..=hi).contains(&d) {
                x
            } else {
                f32::NAN
            }
        };
        [
            on(roots[0] + self.cx, 0.0, self.max),
            on(roots[1] + self.cx, 0.0, self.max),
            on(xr, f32::NEG_INFINITY, 0.0),
            on(xr + self.max, self.max, f32::INFINITY),
        ]
    }
}

#[derive(Clone, Debug)]
struct Layer {
    shape: Shape,
    surface: Surface,
    texture: Texture,
    /// The shape's bounds in the left view (x0, y0, x1, y1).
    bounds: (f32, f32, f32, f32),
}

impl Layer {
    fn new(shape: Shape, surface: Surface, texture: Texture) -> Layer {
        let bounds = shape.bounds();
        Layer { shape, surface, texture, bounds }
    }

    fn may_cover_left(&self, x: f32, y: f32) -> bool {
        let (x0, y0, x1, y1) = self.bounds;
        x >= x0 && x <= x1 && y >= y0 && y <= y1
    }

    /// A right-view point shows left positions `xr + d`, d in [0, max].
    fn may_cover_right(&self, xr: f32, y: f32) -> bool {
        let (x0, y0, x1, y1) = self.bounds;
        xr >= x0 - self.surface.max && xr <= x1 && y >= y0 && y <= y1
    }
}

/// A surface around disparity `d0` at (cx, cy), tilted by at most `tilt` pixels of disparity per
/// pixel, sometimes curved.
fn random_surface(
    rng: &mut SeededRng,
    d0: f32,
    (cx, cy): (f32, f32),
    tilt: f32,
    size: f32,
    max: f32,
    curved: bool,
) -> Surface {
    let curve = if curved { rng.between(-1.0, 1.0) * tilt / size.max(1.0) } else { 0.0 };
    Surface { d0, gx: rng.between(-tilt, tilt), gy: rng.between(-tilt, tilt), curve, cx, cy, max }
}

fn random_layers(rng: &mut SeededRng, height: usize, width: usize, max_disp: f32, mix: Mix) -> Vec<Layer> {
    let (h, w) = (height as f32, width as f32);
    let size = h.min(w);
    // The scene's own range, as a random baseline and focal length give: real pairs mostly use a
    // part of the volume, and every part of it must be seen in training.
    let top = max_disp * rng.between(0.25, 1.0);
    let perspective = mix.perspective > 0.0 && rng.chance(mix.perspective);
    // In perspective, slants grow with the disparity (see `Surface::steepened`).
    let slant = |s: Surface| if perspective { s.steepened(s.d0 / top) } else { s };
    let (d0, curved) = (rng.between(0.0, 0.4) * top, rng.chance(0.3));
    let surface = slant(random_surface(rng, d0, (w / 2.0, h / 2.0), 0.15, size, top, curved));
    let mut layers = vec![Layer::new(Shape::Everywhere, surface, random_background_texture(rng, size))];
    if rng.chance(0.4) {
        // A floor: nearer row by row below where it meets the background.
        let y0 = rng.between(0.3, 0.8) * h;
        let behind = layers[0].surface.at(w / 2.0, y0);
        let floor = Surface {
            d0: behind,
            gx: rng.between(-0.05, 0.05),
            gy: rng.between(0.05, 0.4),
            curve: 0.0,
            cx: w / 2.0,
            cy: y0,
            max: top,
        };
        layers.push(Layer::new(Shape::Below { y0 }, floor, random_background_texture(rng, size)));
    }
    for _ in 0..rng.usize(6..=24) {
        let (cx, cy) = (rng.between(-0.1, 1.1) * w, rng.between(-0.1, 1.1) * h);
        let mut r = rng.between(0.03, 0.3) * size;
        let angle = rng.between(0.0, std::f32::consts::TAU);
        let (cos, sin) = (angle.cos(), angle.sin());
        let mut shape = match rng.usize(0..=7) {
            0 | 1 => Shape::Ellipse { cx, cy, rx: r, ry: r * rng.between(0.3, 1.0), cos, sin },
            // Slender ellipses: leaves and blades, whose tips the 1/4-resolution volume loses.
            2 => Shape::Ellipse { cx, cy, rx: r, ry: r * rng.between(0.06, 0.3), cos, sin },
            3..=5 => {
                Shape::Polygon { cx, cy, radii: (0..rng.usize(3..=9)).map(|_| r * rng.between(0.4, 1.0)).collect() }
            }
            _ => Shape::Bar { cx, cy, half_len: r * 1.5, half_thick: rng.between(0.5, 3.0), cos, sin },
        };
        // In front of whatever it stands before, anywhere up to the scene's maximum.
        let behind = visible_left(&layers, cx.clamp(0.0, w), cy.clamp(0.0, h)).1;
        let d0 = behind + rng.between(0.0, 1.0) * (0.97 * top - behind).max(0.0);
        if perspective {
            (shape, r) = in_perspective(rng, shape, r, d0, size);
        }
        let curved = rng.chance(0.3);
        let surface = slant(random_surface(rng, d0, (cx, cy), 0.3, r, top, curved));
        layers.push(Layer::new(shape, surface, random_texture(rng, r)));
    }
    // No draw at all without it, so that the scenes of a seed stay what they were.
    if mix.near > 0.0 && rng.chance(mix.near) {
        near_plant(rng, &mut layers, (w, h), top);
    }
    layers
}

/// `shape` (of radius `r`) resized as a camera sees an object at disparity `d0`: its radius
/// `d0 · S / 2B` for a physical size S drawn between 0.6 and 6 times the baseline B (within 1–80 %
/// of the scene's size). A nearer object looks larger, so few near objects are narrower than their
/// disparity; drawn at a size of their own, most are, which real objects seldom are. (Training on
/// a share of such scenes did not help the held-out scenes: docs/model-card.md, "Scenes in perspective".)
fn in_perspective(rng: &mut SeededRng, shape: Shape, r: f32, d0: f32, size: f32) -> (Shape, f32) {
    let radius = (d0 * 0.3 * 10f32.powf(rng.between(0.0, 1.0))).clamp(0.01 * size, 0.8 * size);
    (shape.scaled(radius / r), radius)
}

/// A large object near the camera with thin parts: 4–12 slender leaves radiating from a point in
/// the nearest half of the range, sometimes with a blob at their root. The other objects are
/// small, so few pixels of a scene lie near its largest disparity, and the model was worst there
/// (held-out bad-2 twice the average above half the range), as on real pairs where a near object
/// fills much of the view.
fn near_plant(rng: &mut SeededRng, layers: &mut Vec<Layer>, (w, h): (f32, f32), top: f32) {
    let size = h.min(w);
    let (cx, cy) = (rng.between(0.1, 0.9) * w, rng.between(0.2, 0.9) * h);
    let base = rng.between(0.55, 0.9) * top;
    for _ in 0..rng.usize(4..=12) {
        let rx = rng.between(0.15, 0.55) * size;
        let ry = rx * rng.between(0.08, 0.4);
        let angle = rng.between(0.0, std::f32::consts::TAU);
        let (cos, sin) = (angle.cos(), angle.sin());
        let (lx, ly) = (cx + 0.9 * rx * cos, cy + 0.9 * rx * sin);
        let d0 = (base + rng.between(-0.08, 0.06) * top).min(0.97 * top);
        let curved = rng.chance(0.5);
        let surface = random_surface(rng, d0, (lx, ly), 0.3, rx, top, curved);
        let shape = Shape::Ellipse { cx: lx, cy: ly, rx, ry, cos, sin };
        layers.push(Layer::new(shape, surface, random_texture(rng, rx)));
    }
    if rng.chance(0.5) {
        let r = rng.between(0.08, 0.25) * size;
        let surface = random_surface(rng, base, (cx, cy), 0.3, r, top, true);
        let shape = Shape::Ellipse { cx, cy, rx: r, ry: r * rng.between(0.6, 1.0), cos: 1.0, sin: 0.0 };
        layers.push(Layer::new(shape, surface, random_texture(rng, r)));
    }
}

/// The nearest layer at left position (x, y): its index and disparity.
fn visible_left(layers: &[Layer], x: f32, y: f32) -> (usize, f32) {
    let mut best = (0, f32::NEG_INFINITY);
    for (i, l) in layers.iter().enumerate() {
        if l.may_cover_left(x, y) && l.shape.contains(x, y) {
            let d = l.surface.at(x, y);
            if d > best.1 {
                best = (i, d);
            }
        }
    }
    best
}

/// The nearest layer seen at right position (xr, y): its index and the left position it shows.
fn visible_right(layers: &[Layer], xr: f32, y: f32) -> (usize, f32) {
    let mut best = (0, f32::NEG_INFINITY, xr);
    for (i, l) in layers.iter().enumerate().filter(|(_, l)| l.may_cover_right(xr, y)) {
        for x in l.surface.seen_from(xr, y) {
            let d = l.surface.at(x, y);
            if (x - xr - d).abs() < 0.05 && l.shape.contains(x, y) && d > best.1 {
                best = (i, d, x);
            }
        }
    }
    (best.0, best.2)
}

/// What a share of the scenes gets beyond the plain mix; the default, nothing (no random number is
/// drawn for a share of 0, so the scenes of every seed stay what they were).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Mix {
    /// The share of scenes with a near plant (`near_plant`).
    pub near: f32,
    /// The share of scenes in perspective: objects sized (`in_perspective`) and surfaces slanted
    /// (`Surface::steepened`) as their disparity says.
    pub perspective: f32,
    /// The share of scenes built in 3D and ray cast (`solid.rs`) instead of painted in layers.
    pub solid: f32,
    /// The share of the scenes built in 3D with thin and see-through structures (fences, lattices,
    /// wheels with spokes, wires, stems) and an object at the left border ([`solid`]'s
    /// `Rig::thin_structures`).
    pub thin: f32,
    /// The share of scenes seen through real cameras ([`camera::through_cameras`]: imperfect
    /// rectification, blur, vignetting, sensor noise, JPEG).
    pub camera: f32,
}

/// A scene painted in disparity layers, or built in 3D.
enum Scene {
    Layers(Vec<Layer>),
    Solid(solid::Scene),
}

/// The scene of `seed`: an `height × width` pair and its left disparity in [0, `max_disp`), images
/// in [0, 1].
pub fn scene(seed: u64, height: usize, width: usize, max_disp: f32) -> Sample {
    zoomed_scene(seed, height, width, max_disp, 1.0, Mix::default())
}

/// [`scene`] rendered at `1/zoom` of the size and up-sampled bicubically to `height × width`, the
/// ground truth exact at the full size: what the network sees when `infer` up-samples a pair whose
/// disparities leave the model's range unused. `mix` says what shares of the scenes get more.
pub fn zoomed_scene(seed: u64, height: usize, width: usize, max_disp: f32, zoom: f32, mix: Mix) -> Sample {
    let mut rng = SeededRng::new(seed ^ 0x05EE_D0F5_CE7E);
    let small = |n: usize| ((n as f32 / zoom).round() as usize).clamp(1, n);
    let (h, w) = (small(height), small(width));
    let (sy, sx) = (height as f32 / h as f32, width as f32 / w as f32);
    // Disparities scale with the width: the scene's range is `max_disp` at the full size.
    let range = max_disp / sx - 1.0;
    // No draw at all without 3D scenes, so that the scenes of a seed stay what they were.
    let scene = if mix.solid > 0.0 && rng.chance(mix.solid) {
        let thin = mix.thin > 0.0 && rng.chance(mix.thin);
        Scene::Solid(solid::random_scene(&mut rng, h, w, range, thin))
    } else {
        Scene::Layers(random_layers(&mut rng, h, w, range, mix))
    };
    let (mut left, mut right) = match &scene {
        Scene::Layers(layers) => render(layers, h, w),
        Scene::Solid(s) => s.render(h, w),
    };
    let dark = rng.chance(0.1).then(|| rng.between(0.15, 0.5));
    views_apart(&mut left, &mut right, h, w, dark, &mut rng);
    if (h, w) != (height, width) {
        let up = |planes: Vec<f32>| RgbImage { width: w, height: h, planes }.resized(width, height).planes;
        (left, right) = (up(left), up(right));
    }
    // At the sensor's size, after everything else (and no draw without the share).
    if mix.camera > 0.0 && rng.chance(mix.camera) {
        camera::through_cameras(&mut left, &mut right, height, width, &mut rng);
    }
    let mut disp = vec![0.0; height * width];
    for y in 0..height {
        for x in 0..width {
            let (lx, ly) = ((x as f32 + 0.5) / sx, (y as f32 + 0.5) / sy);
            disp[y * width + x] = sx
                * match &scene {
                    Scene::Layers(layers) => visible_left(layers, lx, ly).1,
                    Scene::Solid(s) => s.disparity(lx, ly),
                };
        }
    }
    Sample { height, width, left, right, disp }
}

/// Both views (RGB planes), each pixel the mean of 2×2 samples.
fn render(layers: &[Layer], height: usize, width: usize) -> (Vec<f32>, Vec<f32>) {
    let images = images();
    crate::supersample::both_views(height, width, |x, y| {
        let (i, _) = visible_left(layers, x, y);
        let (j, lx) = visible_right(layers, x, y);
        (layers[i].texture.color(x, y, images), layers[j].texture.color(lx, y, images))
    })
}

/// Photometric augmentation for real pairs (`train --augment`): what [`scene`] does to its views,
/// without the dark scenes. The ground truth is unchanged.
pub fn augment(s: &mut Sample, rng: &mut SeededRng) {
    views_apart(&mut s.left, &mut s.right, s.height, s.width, None, rng);
}

/// Gain, gamma and noise drawn for each view, and with probability 0.4 a right-image eraser.
fn views_apart(
    left: &mut [f32],
    right: &mut [f32],
    height: usize,
    width: usize,
    dark: Option<f32>,
    rng: &mut SeededRng,
) {
    for img in [&mut *left, &mut *right] {
        photometric(img, height * width, dark, rng);
    }
    if rng.chance(0.4) {
        erase(right, height, width, rng);
    }
}

/// Gain per channel, gamma and noise, drawn for each view; `dark` scales the whole scene.
fn photometric(img: &mut [f32], hw: usize, dark: Option<f32>, rng: &mut SeededRng) {
    let gamma = rng.between(0.75, 1.35);
    let gain = rng.between(0.8, 1.2) * dark.unwrap_or(1.0);
    let noise = rng.between(0.0, 0.025);
    for k in 0..3 {
        let g = gain * rng.between(0.92, 1.08);
        let n = rng.normal(&[hw], noise);
        for (v, e) in img[k * hw..(k + 1) * hw].iter_mut().zip(n.data()) {
            *v = (v.max(0.0).powf(gamma) * g + e).clamp(0.0, 1.0);
        }
    }
}

/// A rectangle of the right image filled with its mean colour: the network must fill in what one
/// view cannot see.
fn erase(img: &mut [f32], height: usize, width: usize, rng: &mut SeededRng) {
    let (eh, ew) = (rng.usize(height / 10..=height / 4).max(1), rng.usize(width / 10..=width / 4).max(1));
    let (y0, x0) = (rng.usize(0..=height - eh), rng.usize(0..=width - ew));
    let hw = height * width;
    for k in 0..3 {
        let plane = &mut img[k * hw..(k + 1) * hw];
        let mean = plane.iter().sum::<f32>() / hw as f32;
        for y in y0..y0 + eh {
            plane[y * width + x0..y * width + x0 + ew].fill(mean);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Each surface point the left view sees is, in the right view, either shown or hidden by
    /// something nearer: the right view's inversion of every surface (slanted, curved, floors)
    /// finds it.
    #[test]
    fn the_right_view_never_shows_what_lies_behind_a_visible_point() {
        let (h, w) = (48, 112);
        let (mut seen, mut hidden) = (0, 0);
        for seed in 0..50 {
            // Half the scenes with a near plant, whose leaves overlap each other, half in perspective.
            let mix = Mix { near: 0.5, perspective: 0.5, ..Mix::default() };
            let layers = random_layers(&mut SeededRng::new(seed), h, w, 64.0, mix);
            for y in 0..h {
                for x in 0..w {
                    let (sx, sy) = (x as f32 + 0.5, y as f32 + 0.5);
                    let (i, d) = visible_left(&layers, sx, sy);
                    let xr = sx - d;
                    let (j, lx) = visible_right(&layers, xr, sy);
                    let shown = lx - xr;
                    assert!(
                        shown >= d - 0.05,
                        "seed {seed} ({x}, {y}): layer {i} at {d}, the right view shows {j} at {shown} {:?} {:?}",
                        layers[i].surface,
                        layers[i].shape
                    );
                    if j == i && (lx - sx).abs() < 0.05 {
                        seen += 1;
                    } else {
                        hidden += 1;
                    }
                }
            }
        }
        // Most points are seen by both views; occlusions exist too.
        assert!(seen > 4 * hidden && hidden > 0, "seen {seen}, hidden {hidden}");
    }

    /// A scene zoomed by 2 is the scene of half its size and range, up-sampled: its views, 2×2
    /// box-averaged, give the small scene's views back, and its ground truth, halved, the small
    /// one's wherever the four pixels lie on one surface.
    #[test]
    fn a_zoomed_scene_is_the_smaller_scene_up_sampled() {
        let (h, w, d) = (40, 96, 48.0);
        for seed in 0..6 {
            let small = scene(seed, h, w, d);
            let big = zoomed_scene(seed, 2 * h, 2 * w, 2.0 * d, 2.0, Mix::default());
            let at = |v: &[f32], k: usize, x: usize, y: usize| v[k * 4 * h * w + y * 2 * w + x];
            let (mut image_err, mut n) = (0.0f64, 0);
            let (mut close, mut flat) = (0, 0);
            for y in 0..h {
                for x in 0..w {
                    let quad = [(2 * x, 2 * y), (2 * x + 1, 2 * y), (2 * x, 2 * y + 1), (2 * x + 1, 2 * y + 1)];
                    for k in 0..3 {
                        let mean = quad.iter().map(|&(bx, by)| at(&big.left, k, bx, by)).sum::<f32>() / 4.0;
                        image_err += (mean - small.left[k * h * w + y * w + x]).abs() as f64;
                        n += 1;
                    }
                    let gts = quad.map(|(bx, by)| at(&big.disp, 0, bx, by) / 2.0);
                    let spread = gts.iter().fold(0.0f32, |m, &g| m.max((g - gts[0]).abs()));
                    if spread < 0.5 {
                        flat += 1;
                        let mean = gts.iter().sum::<f32>() / 4.0;
                        close += ((mean - small.disp[y * w + x]).abs() < 0.01) as usize;
                    }
                }
            }
            let image_err = image_err / n as f64;
            assert!(image_err < 0.03, "seed {seed}: views differ by {image_err} on average");
            assert!(close as f64 > 0.95 * flat as f64, "seed {seed}: ground truth agrees at {close} of {flat}");
        }
    }

    /// A near plant puts more of a scene's pixels in the nearest half of its range.
    #[test]
    fn near_plants_fill_the_near_half_of_the_range() {
        let (h, w, d) = (48, 128, 96.0);
        let share_near = |near: f32| {
            let (mut near_px, mut all) = (0, 0);
            for seed in 0..40 {
                let s = zoomed_scene(seed, h, w, d, 1.0, Mix { near, ..Mix::default() });
                let top = s.disp.iter().fold(0.0f32, |m, &v| m.max(v));
                near_px += s.disp.iter().filter(|&&v| v > 0.5 * top).count();
                all += s.disp.len();
            }
            near_px as f64 / all as f64
        };
        let (without, with) = (share_near(0.0), share_near(1.0));
        assert!(with > 1.5 * without, "near half: {without:.3} of the pixels without plants, {with:.3} with");
    }

    /// In perspective the nearer half of a scene's objects is larger and steeper than the farther
    /// half; otherwise sizes and slants do not depend on the disparity.
    #[test]
    fn in_perspective_nearer_objects_look_larger_and_steeper() {
        let ratios = |perspective: f32| {
            let (mut near, mut far) = ([0.0f64; 2], [0.0f64; 2]);
            for seed in 0..60 {
                let mix = Mix { perspective, ..Mix::default() };
                let layers = random_layers(&mut SeededRng::new(seed), 96, 256, 128.0, mix);
                // Not the background and floor; d0 against the median of the scene's objects.
                let objects: Vec<&Layer> = layers
                    .iter()
                    .filter(|l| matches!(l.shape, Shape::Ellipse { .. } | Shape::Polygon { .. } | Shape::Bar { .. }))
                    .collect();
                let mut d0s: Vec<f32> = objects.iter().map(|l| l.surface.d0).collect();
                d0s.sort_by(f32::total_cmp);
                let median = d0s[d0s.len() / 2];
                for l in objects {
                    let (x0, _, x1, _) = l.bounds;
                    let half = if l.surface.d0 >= median { &mut near } else { &mut far };
                    half[0] += f64::from(x1 - x0);
                    half[1] += f64::from(l.surface.gx.abs() + l.surface.gy.abs());
                }
            }
            (near[0] / far[0], near[1] / far[1])
        };
        let (size, slant) = ratios(0.0);
        assert!(
            (0.7..1.4).contains(&size) && (0.7..1.4).contains(&slant),
            "apart: near/far size {size:.2}, slant {slant:.2}"
        );
        let (size, slant) = ratios(1.0);
        assert!(size > 1.3 && slant > 1.5, "in perspective: near/far size {size:.2}, slant {slant:.2}");
    }
}
