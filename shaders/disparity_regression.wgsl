// DisparityRegression: disp = Σ_d d·p_d over the middle axis of an (outer, D, inner) window into an
// (outer, inner) window, and its backward gp_d = d·g; or over the planes within `radius` of the most
// probable one, renormalized. One invocation per (outer, inner) position.

struct Axis {
    outer: u32, len: u32, inner: u32,
    base0: u32, base1: u32, base2: u32,
    radius: u32,
}

@group(0) @binding(0) var<uniform> a: Axis;
@group(0) @binding(1) var<storage, read> prob: array<f32>;
@group(0) @binding(2) var<storage, read_write> disp: array<f32>;
@group(0) @binding(1) var<storage, read> gy: array<f32>;
@group(0) @binding(2) var<storage, read_write> gp: array<f32>;

const WG: u32 = 64u;

@compute @workgroup_size(WG)
fn disparity_regression(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                        @builtin(local_invocation_index) li: u32) {
    let idx = (wg.x + wg.y * nwg.x) * WG + li;
    if idx >= a.outer * a.inner { return; }
    let at = (idx / a.inner) * a.len * a.inner + idx % a.inner;
    var sum = 0.0;
    for (var d = 0u; d < a.len; d++) { sum += f32(d) * prob[a.base0 + at + d * a.inner]; }
    disp[a.base1 + idx] = sum;
}

// The first most probable plane; then the window around it, clipped to the planes there are.
@compute @workgroup_size(WG)
fn disparity_regression_window(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                               @builtin(local_invocation_index) li: u32) {
    let idx = (wg.x + wg.y * nwg.x) * WG + li;
    if idx >= a.outer * a.inner { return; }
    let at = a.base0 + (idx / a.inner) * a.len * a.inner + idx % a.inner;
    var best = 0u;
    var highest = prob[at];
    for (var d = 1u; d < a.len; d++) {
        let v = prob[at + d * a.inner];
        if v > highest { highest = v; best = d; }
    }
    var total = 0.0;
    var weighted = 0.0;
    for (var d = select(0u, best - a.radius, best > a.radius); d < min(best + a.radius + 1u, a.len); d++) {
        let v = prob[at + d * a.inner];
        total += v;
        weighted += f32(d) * v;
    }
    disp[a.base1 + idx] = select(f32(best), weighted / total, total != 0.0);
}

@compute @workgroup_size(WG)
fn disparity_regression_backward(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                                 @builtin(local_invocation_index) li: u32) {
    let idx = (wg.x + wg.y * nwg.x) * WG + li;
    if idx >= a.outer * a.inner { return; }
    let at = (idx / a.inner) * a.len * a.inner + idx % a.inner;
    let g = gy[a.base0 + idx];
    for (var d = 0u; d < a.len; d++) { gp[a.base1 + at + d * a.inner] = f32(d) * g; }
}
