// F.normalize(p=1, eps=1e-12) along the middle axis of an (outer, len, inner) window:
// one invocation per (outer, inner) position.

struct Axis {
    outer: u32, len: u32, inner: u32,
    base0: u32, base1: u32, base2: u32,
}

@group(0) @binding(0) var<uniform> a: Axis;
@group(0) @binding(1) var<storage, read> x: array<f32>;
@group(0) @binding(2) var<storage, read_write> y: array<f32>;
@group(0) @binding(2) var<storage, read> gy: array<f32>;
@group(0) @binding(3) var<storage, read_write> gx: array<f32>;

const WG: u32 = 64u;
const EPS: f32 = 1e-12;

// Element offset of (outer, 0, inner) of the invocation, or none.
fn first(wg: vec3<u32>, nwg: vec3<u32>, li: u32) -> vec2<u32> {
    let idx = (wg.x + wg.y * nwg.x) * WG + li;
    let o = idx / a.inner;
    return vec2<u32>((o * a.len) * a.inner + idx % a.inner, u32(idx < a.outer * a.inner));
}

@compute @workgroup_size(WG)
fn l1_normalize(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                @builtin(local_invocation_index) li: u32) {
    let at = first(wg, nwg, li);
    if at.y == 0u { return; }
    var norm = 0.0;
    for (var k = 0u; k < a.len; k++) { norm += abs(x[a.base0 + at.x + k * a.inner]); }
    norm = max(norm, EPS);
    for (var k = 0u; k < a.len; k++) {
        y[a.base1 + at.x + k * a.inner] = x[a.base0 + at.x + k * a.inner] / norm;
    }
}

// gx = g/n − sign(x)·(Σ g·x)/n² for n = Σ|x| > eps, else g/eps.
@compute @workgroup_size(WG)
fn l1_normalize_backward(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                         @builtin(local_invocation_index) li: u32) {
    let at = first(wg, nwg, li);
    if at.y == 0u { return; }
    var norm = 0.0;
    var dot = 0.0;
    for (var k = 0u; k < a.len; k++) {
        let v = x[a.base0 + at.x + k * a.inner];
        norm += abs(v);
        dot += gy[a.base1 + at.x + k * a.inner] * v;
    }
    let clamped = norm <= EPS;
    let n = max(norm, EPS);
    for (var k = 0u; k < a.len; k++) {
        let v = x[a.base0 + at.x + k * a.inner];
        let through_norm = select(sign(v) * dot / (n * n), 0.0, clamped);
        gx[a.base2 + at.x + k * a.inner] = gy[a.base1 + at.x + k * a.inner] / n - through_norm;
    }
}
