// Smooth L1 loss (beta 1) over valid pixels, 0 < target < max_disp, mean over those pixels
// (see gastereo_ref::smooth_l1). Partial sums per workgroup, then one workgroup totals them.

struct Loss {
    len: u32,
    max_disp: f32,
    // The loss gradient (smooth_l1_backward) and where this window's partials go.
    grad: f32,
    first_partial: u32,
    partials: u32,
    base0: u32, base1: u32, base2: u32,
}

@group(0) @binding(0) var<uniform> k: Loss;
// smooth_l1_partials: pred, target → partials (sum, count) per workgroup
@group(0) @binding(1) var<storage, read> pred: array<f32>;
@group(0) @binding(2) var<storage, read> target_disp: array<f32>;
@group(0) @binding(3) var<storage, read_write> partial_sums: array<vec2<f32>>;
// smooth_l1_total: partials → (mean loss, count)
@group(0) @binding(1) var<storage, read> partial_in: array<vec2<f32>>;
@group(0) @binding(2) var<storage, read_write> total: array<f32>;
// smooth_l1_backward: pred, target, total → gradient of pred
@group(0) @binding(3) var<storage, read> total_in: array<f32>;
@group(0) @binding(4) var<storage, read_write> gpred: array<f32>;

const WG: u32 = 256u;

var<workgroup> red: array<vec2<f32>, WG>;

fn reduce(li: u32, v: vec2<f32>) -> vec2<f32> {
    red[li] = v;
    workgroupBarrier();
    for (var s = WG / 2u; s > 0u; s = s / 2u) {
        if li < s { red[li] += red[li + s]; }
        workgroupBarrier();
    }
    return red[0];
}

fn group(wg: vec3<u32>, nwg: vec3<u32>) -> u32 {
    return wg.x + wg.y * nwg.x;
}

@compute @workgroup_size(WG)
fn smooth_l1_partials(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                      @builtin(local_invocation_index) li: u32) {
    let gi = group(wg, nwg);
    let i = gi * WG + li;
    var v = vec2<f32>(0.0);
    if i < k.len {
        let t = target_disp[k.base1 + i];
        if t > 0.0 && t < k.max_disp {
            let e = abs(pred[k.base0 + i] - t);
            v = vec2<f32>(select(e - 0.5, 0.5 * e * e, e < 1.0), 1.0);
        }
    }
    let r = reduce(li, v);
    if li == 0u && gi * WG < k.len { partial_sums[k.first_partial + gi] = r; }
}

@compute @workgroup_size(WG)
fn smooth_l1_total(@builtin(local_invocation_index) li: u32) {
    var v = vec2<f32>(0.0);
    for (var i = li; i < k.partials; i += WG) { v += partial_in[i]; }
    let r = reduce(li, v);
    if li == 0u {
        total[0] = select(0.0, r.x / r.y, r.y > 0.0);
        total[1] = r.y;
    }
}

@compute @workgroup_size(WG)
fn smooth_l1_backward(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                      @builtin(local_invocation_index) li: u32) {
    let i = group(wg, nwg) * WG + li;
    if i >= k.len { return; }
    let t = target_disp[k.base1 + i];
    let count = max(total_in[1], 1.0);
    gpred[k.base2 + i] = select(0.0, k.grad * clamp(pred[k.base0 + i] - t, -1.0, 1.0) / count, t > 0.0 && t < k.max_disp);
}
