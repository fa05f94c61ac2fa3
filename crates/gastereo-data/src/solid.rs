//! Scenes built in 3D, as FlyingThings3D builds them: a pinhole stereo rig (focal length, baseline
//! and principal point drawn for each scene), solid objects (ellipsoids, boxes, prisms and other
//! convex polyhedra, cylinders and thin rods, tori, flat leaves) at depths drawn uniformly in
//! disparity, turned at random and textured in their own coordinates, a floor and a back wall at
//! finite depth or a far background near disparity 0, lit by one light (Lambertian shading, a
//! specular highlight, cast shadows). Each view is ray cast from its own camera, so occlusions
//! are exact in both; each pixel averages 2×2 rays; the ground truth is f·B/z at the left
//! pixel's centre, sub-pixel exact. The flat generator (`synth.rs`) paints disparity surfaces; here
//! disparities, sizes, slants and shading follow from the geometry.

use crate::textures::{images, random_background_texture, random_texture, Texture};
use gastereo_core::SeededRng;

type V3 = [f32; 3];

fn add(a: V3, b: V3) -> V3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn mul(a: V3, k: f32) -> V3 {
    [a[0] * k, a[1] * k, a[2] * k]
}
fn cross(a: V3, b: V3) -> V3 {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

fn dot(a: V3, b: V3) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn normalized(a: V3) -> V3 {
    mul(a, 1.0 / dot(a, a).sqrt().max(1e-12))
}

/// A rotation, as its three columns (the object's axes in the world).
#[derive(Clone, Copy, Debug)]
struct Rotation([V3; 3]);

impl Rotation {
    fn random(rng: &mut SeededRng) -> Rotation {
        // A uniformly random unit quaternion (Shoemake).
        let (u1, u2, u3) = (rng.between(0.0, 1.0), rng.between(0.0, 1.0), rng.between(0.0, 1.0));
        let tau = std::f32::consts::TAU;
        let (a, b) = ((1.0 - u1).sqrt(), u1.sqrt());
        let (w, x, y, z) = (a * (tau * u2).sin(), a * (tau * u2).cos(), b * (tau * u3).sin(), b * (tau * u3).cos());
        Rotation([
            [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y + w * z), 2.0 * (x * z - w * y)],
            [2.0 * (x * y - w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z + w * x)],
            [2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y)],
        ])
    }

    /// A world vector in the object's coordinates.
    fn to_local(self, v: V3) -> V3 {
        [dot(self.0[0], v), dot(self.0[1], v), dot(self.0[2], v)]
    }

    /// A rotation whose local y axis (a cylinder's, a torus's) points along `axis` (unit).
    fn along(axis: V3) -> Rotation {
        let helper = if axis[0].abs() < 0.9 { [1.0, 0.0, 0.0] } else { [0.0, 0.0, 1.0] };
        let x = normalized(cross(helper, axis));
        Rotation([x, axis, cross(x, axis)])
    }

    fn to_world(self, v: V3) -> V3 {
        add(add(mul(self.0[0], v[0]), mul(self.0[1], v[1])), mul(self.0[2], v[2]))
    }
}

/// A solid's shape in its own coordinates (centred at the origin).
#[derive(Clone, Debug)]
enum Shape {
    /// Semi-axes.
    Ellipsoid(V3),
    /// The intersection of half-spaces n·p ≤ d: boxes, prisms, random polyhedra.
    Convex(Vec<(V3, f32)>),
    /// Around the local y axis, of this radius and half-height: drums, and thin rods.
    Cylinder { radius: f32, half: f32 },
    /// Around the local y axis: the ring's radius and the tube's.
    Torus { ring: f32, tube: f32 },
    /// A flat ellipse in the local z = 0 plane: a leaf, seen from both sides.
    Leaf { rx: f32, ry: f32 },
}

/// The nearest hit of a local ray (origin o, direction d, unit length) beyond `t_min`: its
/// distance and the local normal there.
fn hit_shape(shape: &Shape, o: V3, d: V3, t_min: f32) -> Option<(f32, V3)> {
    match shape {
        Shape::Ellipsoid(axes) => {
            let (os, ds) = ([0, 1, 2].map(|k| o[k] / axes[k]), [0, 1, 2].map(|k| d[k] / axes[k]));
            let t = nearest_root(dot(ds, ds), 2.0 * dot(os, ds), dot(os, os) - 1.0, t_min)?;
            let p = add(o, mul(d, t));
            Some((t, [0, 1, 2].map(|k| p[k] / (axes[k] * axes[k]))))
        }
        Shape::Convex(planes) => {
            let (mut enter, mut exit, mut normal) = (f32::NEG_INFINITY, f32::INFINITY, [0.0; 3]);
            for &(n, dist) in planes {
                let (along, off) = (dot(n, d), dist - dot(n, o));
                if along.abs() < 1e-9 {
                    if off < 0.0 {
                        return None;
                    }
                    continue;
                }
                let t = off / along;
                if along < 0.0 {
                    if t > enter {
                        (enter, normal) = (t, n);
                    }
                } else {
                    exit = exit.min(t);
                }
            }
            (enter <= exit && enter > t_min).then_some((enter, normal))
        }
        Shape::Cylinder { radius, half } => {
            let mut best: Option<(f32, V3)> = None;
            let mut keep = |t: f32, n: V3| {
                if t > t_min && best.is_none_or(|(b, _)| t < b) {
                    best = Some((t, n));
                }
            };
            let (a, b, c) = (d[0] * d[0] + d[2] * d[2], 2.0 * (o[0] * d[0] + o[2] * d[2]), o[0] * o[0] + o[2] * o[2]);
            for t in roots(a, b, c - radius * radius) {
                let p = add(o, mul(d, t));
                if p[1].abs() <= *half {
                    keep(t, [p[0], 0.0, p[2]]);
                }
            }
            if d[1].abs() > 1e-9 {
                for cap in [-half, *half] {
                    let t = (cap - o[1]) / d[1];
                    let p = add(o, mul(d, t));
                    if p[0] * p[0] + p[2] * p[2] <= radius * radius {
                        keep(t, [0.0, cap.signum(), 0.0]);
                    }
                }
            }
            best
        }
        Shape::Torus { ring, tube } => {
            // The quartic (|p|² + R² − r²)² − 4R²(px² + pz²) along the chord through the bounding
            // sphere: its first change of sign, sampled finely and bisected.
            let bound = ring + tube;
            let (b, c) = (dot(o, d), dot(o, o) - bound * bound);
            let disc = b * b - c;
            if disc < 0.0 {
                return None;
            }
            let (start, end) = ((-b - disc.sqrt()).max(t_min), -b + disc.sqrt());
            let f = |t: f32| {
                let p = add(o, mul(d, t));
                let k = dot(p, p) + ring * ring - tube * tube;
                k * k - 4.0 * ring * ring * (p[0] * p[0] + p[2] * p[2])
            };
            let steps = 128;
            let dt = (end - start) / steps as f32;
            let (mut lo, mut f_lo) = (start, f(start));
            for i in 1..=steps {
                let hi = start + i as f32 * dt;
                if (f(hi) <= 0.0) != (f_lo <= 0.0) && f_lo > 0.0 {
                    let (mut a, mut z) = (lo, hi);
                    for _ in 0..24 {
                        let m = 0.5 * (a + z);
                        if f(m) > 0.0 {
                            a = m;
                        } else {
                            z = m;
                        }
                    }
                    let p = add(o, mul(d, z));
                    let r = (p[0] * p[0] + p[2] * p[2]).sqrt().max(1e-9);
                    return (z > t_min).then_some((z, sub(p, [p[0] * ring / r, 0.0, p[2] * ring / r])));
                }
                (lo, f_lo) = (hi, f(hi));
            }
            None
        }
        Shape::Leaf { rx, ry } => {
            if d[2].abs() < 1e-9 {
                return None;
            }
            let t = -o[2] / d[2];
            let p = add(o, mul(d, t));
            let inside = (p[0] / rx).powi(2) + (p[1] / ry).powi(2) <= 1.0;
            (inside && t > t_min).then_some((t, [0.0, 0.0, -d[2].signum()]))
        }
    }
}

/// The real roots of a·t² + b·t + c = 0, smaller first.
fn roots(a: f32, b: f32, c: f32) -> Vec<f32> {
    if a.abs() < 1e-12 {
        return vec![];
    }
    let disc = b * b - 4.0 * a * c;
    if disc < 0.0 {
        return vec![];
    }
    let q = -0.5 * (b + b.signum() * disc.sqrt());
    let (r0, r1) = (q / a, if q != 0.0 { c / q } else { q / a });
    vec![r0.min(r1), r0.max(r1)]
}

fn nearest_root(a: f32, b: f32, c: f32, t_min: f32) -> Option<f32> {
    roots(a, b, c).into_iter().find(|&t| t > t_min)
}

/// A textured solid placed in the world.
#[derive(Clone, Debug)]
struct Solid {
    shape: Shape,
    centre: V3,
    rotation: Rotation,
    /// The radius of a sphere around the centre that holds the shape, to skip rays quickly.
    bound: f32,
    texture: Texture,
    /// Texture pixels per unit of the object's coordinates.
    texels: f32,
    shininess: f32,
    specular: f32,
}

/// What a ray hits: distance, world normal (facing the ray), and the solid's index and local point.
struct Hit {
    t: f32,
    normal: V3,
    solid: usize,
    local: V3,
}

/// A plane n·p = d in the world, textured in its own 2D coordinates (a floor, a wall).
#[derive(Clone, Debug)]
struct Plane {
    normal: V3,
    dist: f32,
    /// Two directions along the plane for its texture coordinates.
    u: V3,
    v: V3,
    texture: Texture,
    texels: f32,
}

/// A scene: its rig, the planes that close it, its solids and its light.
#[derive(Clone, Debug)]
pub(crate) struct Scene {
    focal: f32,
    baseline: f32,
    cx: f32,
    cy: f32,
    planes: Vec<Plane>,
    solids: Vec<Solid>,
    /// Towards the light (unit), and its ambient share.
    light: V3,
    ambient: f32,
}

/// The nearest point of a ray from `o` along `d` (unit) on any plane or solid, beyond `t_min`.
fn cast(scene: &Scene, o: V3, d: V3, t_min: f32) -> Option<Hit> {
    let mut best: Option<Hit> = None;
    for (i, s) in scene.solids.iter().enumerate() {
        let oc = sub(o, s.centre);
        // Skip the solid unless the ray meets its bounding sphere ahead, nearer than the best.
        let (b, c) = (dot(oc, d), dot(oc, oc) - s.bound * s.bound);
        if b * b - c < 0.0
            || -b + (b * b - c).sqrt() < t_min
            || best.as_ref().is_some_and(|h| h.t < -b - (b * b - c).sqrt())
        {
            continue;
        }
        let (lo, ld) = (s.rotation.to_local(oc), s.rotation.to_local(d));
        if let Some((t, n)) = hit_shape(&s.shape, lo, ld, t_min) {
            if best.as_ref().is_none_or(|h| t < h.t) {
                let local = add(lo, mul(ld, t));
                best = Some(Hit { t, normal: s.rotation.to_world(n), solid: i, local });
            }
        }
    }
    for (k, p) in scene.planes.iter().enumerate() {
        let along = dot(p.normal, d);
        if along.abs() < 1e-9 {
            continue;
        }
        let t = (p.dist - dot(p.normal, o)) / along;
        if t > t_min && best.as_ref().is_none_or(|h| t < h.t) {
            let at = add(o, mul(d, t));
            best = Some(Hit { t, normal: p.normal, solid: usize::MAX - k, local: at });
        }
    }
    best.map(|mut h| {
        if dot(h.normal, d) > 0.0 {
            h.normal = mul(h.normal, -1.0);
        }
        h.normal = normalized(h.normal);
        h
    })
}

impl Scene {
    /// The ray of the camera at (`eye_x`, 0, 0) through image point (x, y).
    fn ray(&self, eye_x: f32, x: f32, y: f32) -> (V3, V3) {
        ([eye_x, 0.0, 0.0], normalized([(x - self.cx) / self.focal, (y - self.cy) / self.focal, 1.0]))
    }

    /// The left view's disparity at (x, y): f·B/z of what its ray hits.
    pub(crate) fn disparity(&self, x: f32, y: f32) -> f32 {
        let (o, d) = self.ray(0.0, x, y);
        cast(self, o, d, 0.0).map_or(0.0, |h| self.focal * self.baseline / (h.t * d[2]))
    }

    /// The colour seen from the camera at (`eye_x`, 0, 0) through (x, y).
    fn shade(&self, eye_x: f32, x: f32, y: f32, images: &[crate::textures::Image]) -> V3 {
        let (o, d) = self.ray(eye_x, x, y);
        let Some(h) = cast(self, o, d, 0.0) else { return [0.0; 3] };
        let (texture, uv, texels, specular, shininess) = if h.solid >= self.solids.len() {
            let p = &self.planes[usize::MAX - h.solid];
            (&p.texture, (dot(h.local, p.u), dot(h.local, p.v)), p.texels, 0.1, 8.0)
        } else {
            let s = &self.solids[h.solid];
            // The two local coordinates across the normal's main axis: textures stay on the solid.
            let n = s.rotation.to_local(h.normal).map(f32::abs);
            let l = h.local;
            let uv = if n[0] >= n[1] && n[0] >= n[2] {
                (l[1], l[2])
            } else if n[1] >= n[2] {
                (l[0], l[2])
            } else {
                (l[0], l[1])
            };
            (&s.texture, uv, s.texels, s.specular, s.shininess)
        };
        let albedo = texture.color(uv.0 * texels, uv.1 * texels, images);
        let at = add(o, mul(d, h.t));
        let lit = dot(h.normal, self.light).max(0.0);
        let shadowed = lit > 0.0 && cast(self, add(at, mul(h.normal, 1e-3 * h.t)), self.light, 0.0).is_some();
        let diffuse = self.ambient + (1.0 - self.ambient) * if shadowed { 0.0 } else { lit };
        let reflected = sub(mul(h.normal, 2.0 * dot(h.normal, self.light)), self.light);
        let highlight = if shadowed { 0.0 } else { specular * dot(reflected, mul(d, -1.0)).max(0.0).powf(shininess) };
        albedo.map(|a| (a * diffuse + highlight).clamp(0.0, 1.0))
    }

    /// Both views (RGB planes, `height × width`), each pixel the mean of 2×2 rays.
    pub(crate) fn render(&self, height: usize, width: usize) -> (Vec<f32>, Vec<f32>) {
        let images = images();
        crate::supersample::both_views(height, width, |x, y| {
            (self.shade(0.0, x, y, images), self.shade(self.baseline, x, y, images))
        })
    }
}

/// A random solid within the unit sphere (scaled afterwards).
fn random_shape(rng: &mut SeededRng) -> Shape {
    match rng.usize(0..=9) {
        0 | 1 => Shape::Ellipsoid([1.0, rng.between(0.3, 1.0), rng.between(0.3, 1.0)]),
        2 => {
            let h = [1.0, rng.between(0.2, 1.0), rng.between(0.2, 1.0)];
            let n = 1.0 / dot(h, h).sqrt();
            Shape::Convex((0..3).flat_map(|k| [-1.0f32, 1.0].map(|s| (unit(k, s), h[k] * n))).collect())
        }
        3 => {
            // A prism: a convex polygon of 3–8 sides extruded along z.
            let sides = rng.usize(3..=8);
            let start = rng.between(0.0, 1.0);
            let depth = rng.between(0.15, 0.55);
            let mut planes: Vec<(V3, f32)> = (0..sides)
                .map(|i| {
                    let a = std::f32::consts::TAU * (i as f32 + start + rng.between(-0.2, 0.2)) / sides as f32;
                    ([a.cos(), a.sin(), 0.0], 0.5)
                })
                .collect();
            planes.extend([(unit(2, -1.0), depth), (unit(2, 1.0), depth)]);
            Shape::Convex(in_unit_sphere(planes))
        }
        4 => {
            // A random polyhedron: 6–14 planes tangent to spheres of radius 0.35–0.55.
            let planes = (0..rng.usize(6..=14))
                .map(|_| {
                    let n = normalized([rng.between(-1.0, 1.0), rng.between(-1.0, 1.0), rng.between(-1.0, 1.0)]);
                    (n, rng.between(0.35, 0.55))
                })
                .collect();
            Shape::Convex(in_unit_sphere(planes))
        }
        5 => Shape::Cylinder { radius: rng.between(0.3, 0.7), half: rng.between(0.3, 0.7) },
        // A thin rod: a pole, a branch, a table leg.
        6 => Shape::Cylinder { radius: rng.between(0.015, 0.06), half: 0.99 },
        7 => {
            let tube = rng.between(0.1, 0.35);
            Shape::Torus { ring: 1.0 - tube, tube }
        }
        _ => Shape::Leaf { rx: 1.0, ry: rng.between(0.08, 0.4) },
    }
}

/// `planes` and the faces of the cube inscribed in the unit sphere: a convex set of them stays
/// within its bounding sphere, which the ray casts rely on.
fn in_unit_sphere(mut planes: Vec<(V3, f32)>) -> Vec<(V3, f32)> {
    let half = 1.0 / 3f32.sqrt();
    planes.extend((0..3).flat_map(|k| [-1.0f32, 1.0].map(|s| (unit(k, s), half))));
    planes
}

fn unit(axis: usize, sign: f32) -> V3 {
    let mut v = [0.0; 3];
    v[axis] = sign;
    v
}

/// `shape` (bounded by radius 1) scaled by `r`.
fn scaled(shape: Shape, r: f32) -> Shape {
    match shape {
        Shape::Ellipsoid(a) => Shape::Ellipsoid(a.map(|v| v * r)),
        Shape::Convex(planes) => Shape::Convex(planes.into_iter().map(|(n, d)| (n, d * r)).collect()),
        Shape::Cylinder { radius, half } => Shape::Cylinder { radius: radius * r, half: half * r },
        Shape::Torus { ring, tube } => Shape::Torus { ring: ring * r, tube: tube * r },
        Shape::Leaf { rx, ry } => Shape::Leaf { rx: rx * r, ry: ry * r },
    }
}

/// A random scene of `height × width` whose disparities stay below `max_disp`: the scene's own
/// largest disparity is drawn between a quarter and all of it, as a random rig gives; `thin` adds
/// [`Rig::thin_structures`].
pub(crate) fn random_scene(rng: &mut SeededRng, height: usize, width: usize, max_disp: f32, thin: bool) -> Scene {
    let (h, w) = (height as f32, width as f32);
    let top = max_disp * rng.between(0.25, 1.0);
    let focal = w * rng.between(0.6, 1.4);
    let (cx, cy) = (w * rng.between(0.45, 0.55), h * rng.between(0.4, 0.6));
    let baseline = 1.0;
    // Depth of the nearest point allowed, and of the back wall or the far background.
    let near = focal * baseline / top;
    let far_d = if rng.chance(0.3) { rng.between(0.2, 2.0).min(0.1 * top) } else { top * rng.between(0.03, 0.35) };
    let far = focal * baseline / far_d;
    let size = h.min(w);
    let mut planes = Vec::new();
    let turn = rng.between(-0.3, 0.3);
    let wall_n = normalized([turn.sin(), rng.between(-0.1, 0.1), -turn.cos()]);
    planes.push(Plane {
        normal: wall_n,
        dist: dot(wall_n, [0.0, 0.0, far]),
        u: normalized([turn.cos(), 0.0, turn.sin()]),
        v: [0.0, 1.0, 0.0],
        texture: random_background_texture(rng, size),
        texels: focal / far * rng.between(0.5, 2.0),
    });
    if rng.chance(0.5) {
        // A floor below the camera, at a height that keeps its nearest row within the range.
        let lowest = (h - cy).max(1.0);
        let height_above = lowest * baseline / top * rng.between(1.0, 3.0);
        planes.push(Plane {
            normal: [0.0, -1.0, 0.0],
            dist: -height_above,
            u: [1.0, 0.0, 0.0],
            v: [0.0, 0.0, 1.0],
            texture: random_background_texture(rng, size),
            texels: focal / (0.5 * (near + far)) * rng.between(0.5, 2.0),
        });
    }
    let rig = Rig { focal, baseline, cx, cy, near, far_d, top, size, width: w, height: h };
    let mut solids = Vec::new();
    for _ in 0..rng.usize(8..=28) {
        // Between the back wall and the nearest depth allowed, uniformly in disparity.
        let d = rng.between(1.2 * far_d, 0.97 * top);
        solids.push(rig.solid(rng, d, (-0.1, 1.1)));
    }
    // From above and from the camera's side of the wall.
    let light = normalized([rng.between(-1.0, 1.0), rng.between(-1.0, -0.2), rng.between(-1.0, -0.1)]);
    let ambient = rng.between(0.25, 0.6);
    // Drawn last, so that the scenes without them stay what they were.
    if thin {
        solids.extend(rig.thin_structures(rng));
    }
    Scene { focal, baseline, cx, cy, planes, solids, light, ambient }
}

/// What placing a solid needs to know of the scene: its rig, depths and size in pixels.
struct Rig {
    focal: f32,
    baseline: f32,
    cx: f32,
    cy: f32,
    /// The nearest depth allowed, the back wall's disparity and the largest disparity.
    near: f32,
    far_d: f32,
    top: f32,
    /// The smaller side of the image, and its sides.
    size: f32,
    width: f32,
    height: f32,
}

impl Rig {
    fn depth(&self, disparity: f32) -> f32 {
        self.focal * self.baseline / disparity
    }

    /// The world point seen at pixel (px, py) at depth z.
    fn point(&self, px: f32, py: f32, z: f32) -> V3 {
        [(px - self.cx) * z / self.focal, (py - self.cy) * z / self.focal, z]
    }

    /// A random solid at disparity `d`, its centre at a column drawn in `columns` (fractions of the
    /// width), 4–40 % of the scene's size.
    fn solid(&self, rng: &mut SeededRng, d: f32, columns: (f32, f32)) -> Solid {
        let z = self.depth(d);
        // Its size on the image: 4–40 % of the scene; its world radius at that depth.
        let r = rng.between(0.04, 0.4) * self.size * z / self.focal;
        // Nearer than the nearest allowed depth it may not come: pushed back if it would.
        let z = z.max(self.near + r);
        let (px, py) = (rng.between(columns.0, columns.1) * self.width, rng.between(-0.1, 1.1) * self.height);
        let centre = self.point(px, py, z);
        let shape = scaled(random_shape(rng), r);
        let texels = self.focal / z * rng.between(0.5, 2.0);
        Solid {
            shape,
            centre,
            rotation: Rotation::random(rng),
            bound: r,
            texture: random_texture(rng, 0.3 * self.size),
            texels,
            shininess: rng.between(4.0, 64.0),
            specular: rng.between(0.0, 0.5),
        }
    }

    /// A rod from `a` to `b` of this radius, textured as the structure it belongs to.
    fn rod(&self, a: V3, b: V3, radius: f32, look: &Solid) -> Solid {
        let axis = sub(b, a);
        let half = 0.5 * dot(axis, axis).sqrt();
        Solid {
            shape: Shape::Cylinder { radius, half },
            centre: mul(add(a, b), 0.5),
            rotation: Rotation::along(normalized(axis)),
            bound: (half * half + radius * radius).sqrt(),
            ..look.clone()
        }
    }

    /// What matching finds hardest and the other solids rarely make: see-through structures of
    /// thin rods (a fence or a lattice, a wheel with spokes), wires across the image, plant stems,
    /// and an object at the left border, where the right view sees nothing of what lies there.
    fn thin_structures(&self, rng: &mut SeededRng) -> Vec<Solid> {
        let mut out = Vec::new();
        for _ in 0..rng.usize(1..=3) {
            let d = rng.between(1.3 * self.far_d, 0.95 * self.top);
            let z = self.depth(d);
            let px = |p: f32| p * z / self.focal;
            // A solid at the structure's depth lends its rods its look (texture, shine).
            let style = self.solid(rng, d, (0.0, 1.0));
            let (ox, oy) = (rng.between(0.0, 1.0) * self.width, rng.between(0.0, 1.0) * self.height);
            let origin = self.point(ox, oy, z);
            // The structure's plane, turned away from facing the camera by up to ~30°.
            let turn = rng.between(-0.5, 0.5);
            let (u, v) = (normalized([turn.cos(), 0.0, turn.sin()]), [0.0, 1.0, 0.0]);
            let at = |a: f32, b: f32| add(origin, add(mul(u, px(a)), mul(v, px(b))));
            match rng.usize(0..=3) {
                0 => {
                    // A fence, or with rails across it a lattice: rods 5–30 px apart.
                    let gap = rng.between(5.0, 30.0);
                    let (wide, tall) = (rng.between(0.3, 1.0) * self.width, rng.between(0.3, 1.0) * self.height);
                    let radius = px(rng.between(0.6, 3.0));
                    let (cols, rows) = ((wide / gap) as usize, (tall / gap) as usize);
                    for i in 0..=cols.min(24) {
                        let a = i as f32 * gap - 0.5 * wide;
                        out.push(self.rod(at(a, -0.5 * tall), at(a, 0.5 * tall), radius, &style));
                    }
                    if rng.chance(0.5) {
                        for j in 0..=rows.min(16) {
                            let b = j as f32 * gap - 0.5 * tall;
                            out.push(self.rod(at(-0.5 * wide, b), at(0.5 * wide, b), radius, &style));
                        }
                    }
                }
                1 => {
                    // A wheel: a rim (a torus) and 8–32 spokes, its plane turned at random.
                    let ring = rng.between(0.1, 0.35) * self.size;
                    let tube = rng.between(1.0, 4.0);
                    let normal = normalized([rng.between(-0.6, 0.6), rng.between(-0.6, 0.6), -1.0]);
                    let rotation = Rotation::along(normal);
                    out.push(Solid {
                        shape: Shape::Torus { ring: px(ring), tube: px(tube) },
                        centre: origin,
                        rotation,
                        bound: px(ring + tube),
                        ..style.clone()
                    });
                    let spokes = rng.usize(8..=32);
                    let radius = px(rng.between(0.4, 1.5));
                    for k in 0..spokes {
                        let a = std::f32::consts::TAU * k as f32 / spokes as f32;
                        let dir = rotation.to_world([a.cos(), 0.0, a.sin()]);
                        out.push(self.rod(origin, add(origin, mul(dir, px(ring))), radius, &style));
                    }
                }
                2 => {
                    // Wires across the whole image, at any slope.
                    for _ in 0..rng.usize(1..=4) {
                        let slope = rng.between(-0.6, 0.6);
                        let (dx, dy) = (slope.cos(), slope.sin());
                        let reach = 1.5 * self.width;
                        let radius = px(rng.between(0.4, 1.5));
                        let b = rng.between(-0.5, 0.5) * self.height;
                        out.push(self.rod(
                            at(-reach * dx, b - reach * dy),
                            at(reach * dx, b + reach * dy),
                            radius,
                            &style,
                        ));
                    }
                }
                _ => {
                    // Plant stems: near-vertical, leaning, 0.5–2 px thick.
                    for _ in 0..rng.usize(3..=10) {
                        let (a, lean) = (rng.between(-0.4, 0.4) * self.width, rng.between(-0.3, 0.3));
                        let long = rng.between(0.2, 0.8) * self.height;
                        let radius = px(rng.between(0.5, 2.0));
                        out.push(self.rod(at(a, 0.5 * long), at(a + lean * long, -0.5 * long), radius, &style));
                    }
                }
            }
        }
        // Something near at the left border, half the time.
        if rng.chance(0.5) {
            let d = rng.between(0.5 * self.top, 0.95 * self.top);
            out.push(self.solid(rng, d, (-0.05, 0.08)));
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every shape's ray hit lies on its surface: for each kind, rays from outside towards the
    /// centre hit it at a distance between the bounding sphere's and the centre's.
    /// Thin structures come on top of the scene of the same seed, and their rods are a few
    /// pixels thick at most.
    #[test]
    fn thin_structures_add_rods_a_few_pixels_thick() {
        for seed in 0..6 {
            let plain = random_scene(&mut SeededRng::new(seed), 60, 120, 48.0, false);
            let thin = random_scene(&mut SeededRng::new(seed), 60, 120, 48.0, true);
            assert!(thin.solids.len() > plain.solids.len());
            let same = |a: &[Solid], b: &[Solid]| format!("{a:?}") == format!("{b:?}");
            assert!(same(&thin.solids[..plain.solids.len()], &plain.solids), "seed {seed}: the scene itself changed");
            let thinnest = thin.solids[plain.solids.len()..]
                .iter()
                .filter_map(|s| match s.shape {
                    Shape::Cylinder { radius, .. } => Some(radius * thin.focal / s.centre[2]),
                    _ => None,
                })
                .fold(f32::INFINITY, f32::min);
            assert!(thinnest <= 3.0, "seed {seed}: the thinnest rod is {thinnest} px");
        }
    }

    #[test]
    fn rays_towards_a_shape_hit_it_within_its_bounds() {
        let mut rng = SeededRng::new(3);
        for _ in 0..200 {
            let shape = random_shape(&mut rng);
            let d = normalized([rng.between(-1.0, 1.0), rng.between(-1.0, 1.0), rng.between(-1.0, 1.0)]);
            let o = mul(d, -3.0);
            if let Some((t, n)) = hit_shape(&shape, o, d, 0.0) {
                assert!((2.0 - 1e-3..=3.0 + 1e-3).contains(&t), "{shape:?}: hit at {t}");
                assert!(dot(n, n) > 0.0, "{shape:?}: no normal");
            } else {
                // Only shapes that leave the centre's ray free can be missed through the centre:
                // a torus's hole, a leaf seen edge-on.
                assert!(matches!(shape, Shape::Torus { .. } | Shape::Leaf { .. }), "{shape:?} missed");
            }
        }
    }

    /// A sphere's hit and the disparity of a fronto-parallel wall are the geometry's.
    #[test]
    fn hits_and_disparities_are_exact() {
        let (t, n) = hit_shape(&Shape::Ellipsoid([2.0; 3]), [0.0, 0.0, -5.0], [0.0, 0.0, 1.0], 0.0).unwrap();
        assert!((t - 3.0).abs() < 1e-5 && n[2] < 0.0);
        let wall = Plane {
            normal: [0.0, 0.0, -1.0],
            dist: -50.0,
            u: [1.0, 0.0, 0.0],
            v: [0.0, 1.0, 0.0],
            texture: Texture { pattern: crate::textures::Pattern::Flat, a: [0.5; 3], b: [0.5; 3] },
            texels: 1.0,
        };
        let scene = Scene {
            focal: 100.0,
            baseline: 2.0,
            cx: 20.0,
            cy: 10.0,
            planes: vec![wall],
            solids: vec![],
            light: [0.0, 0.0, -1.0],
            ambient: 0.5,
        };
        // f·B/z = 100·2/50 = 4 px everywhere on the wall, off-centre rays included.
        for (x, y) in [(20.5, 10.5), (0.5, 0.5), (39.5, 19.5)] {
            assert!((scene.disparity(x, y) - 4.0).abs() < 1e-4, "{}", scene.disparity(x, y));
        }
    }

    /// The right view shows each left pixel's point d pixels to its left, or something nearer: the
    /// two cameras' ray casts agree on the geometry. A point on a silhouette as the right camera
    /// sees it may be missed by a float's width (its ray grazes the surface): one in a thousand.
    #[test]
    fn the_right_view_sees_each_point_at_its_disparity_or_an_occluder() {
        let (mut seen, mut hidden, mut past) = (0, 0, 0);
        for seed in 0..12 {
            let scene = random_scene(&mut SeededRng::new(seed), 40, 96, 48.0, seed % 2 == 1);
            for y in (0..40).step_by(3) {
                for x in (0..96).step_by(3) {
                    let (sx, sy) = (x as f32 + 0.5, y as f32 + 0.5);
                    let d = scene.disparity(sx, sy);
                    assert!(d.is_finite() && (0.0..48.0).contains(&d), "seed {seed}: disparity {d}");
                    let (o, dir) = scene.ray(0.0, sx, sy);
                    let point = add(o, mul(dir, cast(&scene, o, dir, 0.0).unwrap().t));
                    let (or, dr) = scene.ray(scene.baseline, sx - d, sy);
                    let t = cast(&scene, or, dr, 0.0).unwrap().t;
                    let there = sub(point, or);
                    let distance = dot(there, there).sqrt();
                    if (t - distance).abs() < 1e-2 * distance {
                        seen += 1;
                    } else {
                        if t < distance {
                            hidden += 1;
                        } else {
                            past += 1;
                        }
                    }
                }
            }
        }
        // Occluded points are a few in a hundred, as in FlyingThings3D.
        assert!(seen > 4 * hidden && hidden > 0, "{seen} seen, {hidden} hidden");
        assert!(past * 1000 <= seen + hidden, "{past} points missed by the right view of {seen} seen");
    }

    /// Whether the right view sees something nearer than the point at the left view's (x, y), or
    /// anything within a pixel of it on the row.
    fn occluded(scene: &Scene, x: f32, y: f32) -> bool {
        let d = scene.disparity(x, y);
        let (o, dir) = scene.ray(0.0, x, y);
        let point = add(o, mul(dir, cast(scene, o, dir, 0.0).unwrap().t));
        [-1.0, 0.0, 1.0].iter().any(|dx| {
            let (or, dr) = scene.ray(scene.baseline, x - d + dx, y);
            let there = sub(point, or);
            cast(scene, or, dr, 0.0).unwrap().t < 0.99 * dot(there, there).sqrt()
        })
    }

    /// The rendered views agree through the ground truth: the left view's colour at a pixel is the
    /// right view's d pixels to the left (bilinear), wherever the disparity is smooth around it
    /// (no depth edge, no occlusion nearby). Each solid and plane wears one colour here, so that
    /// only geometry, shading and shadows count (and specular highlights, which differ between
    /// views); textures fine enough to alias in one view's 2×2 rays differ more.
    #[test]
    fn the_views_agree_through_the_ground_truth() {
        let (h, w) = (40, 120);
        for seed in 0..6 {
            let mut scene = random_scene(&mut SeededRng::new(100 + seed), h, w, 40.0, seed % 2 == 1);
            let plain = |t: &Texture| Texture { pattern: crate::textures::Pattern::Flat, a: t.a, b: t.a };
            scene.solids.iter_mut().for_each(|s| s.texture = plain(&s.texture));
            scene.planes.iter_mut().for_each(|p| p.texture = plain(&p.texture));
            let (left, right) = scene.render(h, w);
            let disp: Vec<f32> =
                (0..h * w).map(|i| scene.disparity((i % w) as f32 + 0.5, (i / w) as f32 + 0.5)).collect();
            let (mut err, mut n) = (0.0f64, 0usize);
            for y in 1..h - 1 {
                for x in 1..w - 1 {
                    let d = disp[y * w + x];
                    let smooth = [1, w, w + 1, w - 1]
                        .iter()
                        .all(|&k| (disp[y * w + x + k] - d).abs() < 0.3 && (disp[y * w + x - k] - d).abs() < 0.3);
                    let xr = x as f32 - d;
                    if !smooth || xr < 1.0 || xr > (w - 2) as f32 || occluded(&scene, x as f32 + 0.5, y as f32 + 0.5) {
                        continue;
                    }
                    let (x0, f) = (xr.floor() as usize, xr.fract());
                    for k in 0..3 {
                        let row = &right[k * h * w + y * w..];
                        let r = row[x0] * (1.0 - f) + row[x0 + 1] * f;
                        err += f64::from((left[k * h * w + y * w + x] - r).abs());
                    }
                    n += 3;
                }
            }
            let err = err / n as f64;
            assert!(n > 3 * h * w / 4 && err < 0.01, "seed {seed}: {n} samples differ by {err} on average");
        }
    }
}
