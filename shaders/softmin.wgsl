// nn.Softmin over the middle axis of an (outer, len, inner) window: p = softmax(−x).
// One invocation per (outer, inner) position.

struct Axis {
    outer: u32, len: u32, inner: u32,
    base0: u32, base1: u32, base2: u32,
}

@group(0) @binding(0) var<uniform> a: Axis;
@group(0) @binding(1) var<storage, read> x: array<f32>;
@group(0) @binding(2) var<storage, read_write> p: array<f32>;
@group(0) @binding(2) var<storage, read> gy: array<f32>;
@group(0) @binding(3) var<storage, read_write> gx: array<f32>;

const WG: u32 = 64u;

fn first(wg: vec3<u32>, nwg: vec3<u32>, li: u32) -> vec2<u32> {
    let idx = (wg.x + wg.y * nwg.x) * WG + li;
    let o = idx / a.inner;
    return vec2<u32>((o * a.len) * a.inner + idx % a.inner, u32(idx < a.outer * a.inner));
}

@compute @workgroup_size(WG)
fn softmin(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
           @builtin(local_invocation_index) li: u32) {
    let at = first(wg, nwg, li);
    if at.y == 0u { return; }
    var lowest = 3.4e38;
    for (var k = 0u; k < a.len; k++) { lowest = min(lowest, x[a.base0 + at.x + k * a.inner]); }
    var total = 0.0;
    for (var k = 0u; k < a.len; k++) { total += exp(lowest - x[a.base0 + at.x + k * a.inner]); }
    for (var k = 0u; k < a.len; k++) {
        p[a.base1 + at.x + k * a.inner] = exp(lowest - x[a.base0 + at.x + k * a.inner]) / total;
    }
}

// From the output p (binding 1): gx = −p·(g − Σ g·p).
@compute @workgroup_size(WG)
fn softmin_backward(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                    @builtin(local_invocation_index) li: u32) {
    let at = first(wg, nwg, li);
    if at.y == 0u { return; }
    var dot = 0.0;
    for (var k = 0u; k < a.len; k++) {
        dot += gy[a.base1 + at.x + k * a.inner] * x[a.base0 + at.x + k * a.inner];
    }
    for (var k = 0u; k < a.len; k++) {
        let i = at.x + k * a.inner;
        gx[a.base2 + i] = -x[a.base0 + i] * (gy[a.base1 + i] - dot);
    }
}
