// Batch norm with the official sync_bn semantics (see gastereo_ref::batch_norm).
//
// Per-channel state lives in `st`, slot-major (slot·C + c): the sums of bn_sums, the statistics and
// the coefficients bn_finish derives from them, the gradients of γ and β.
//   0 s1 = Σ(a − ca)   1 s2 = Σ(a − ca)(b − cb)   2 mean   3 sigma   4 scale γ/σ   5 β
//   6 k2   7 k3   8 new running_mean   9 new running_var   10 grad γ   11 grad β
// Slot 12 (ZERO) reads as 0.

struct Bn {
    c_total: u32, c0: u32, c_len: u32, spatial: u32,
    // bn_sums
    ca_slot: u32, cb_slot: u32, accumulate: u32,
    // bn_finish: the mode, elements per channel M, eps and momentum (f32 bits)
    mode: u32, count: f32, eps: f32, momentum: f32,
    base0: u32, base1: u32, base2: u32,
}

@group(0) @binding(0) var<uniform> k: Bn;
// bn_sums: a, b → st
@group(0) @binding(1) var<storage, read> a: array<f32>;
@group(0) @binding(2) var<storage, read> b: array<f32>;
@group(0) @binding(3) var<storage, read_write> st_sums: array<f32>;
// bn_finish: γ, β, running_mean, running_var → st
@group(0) @binding(1) var<storage, read> gamma: array<f32>;
@group(0) @binding(2) var<storage, read> beta: array<f32>;
@group(0) @binding(3) var<storage, read> running_mean: array<f32>;
@group(0) @binding(4) var<storage, read> running_var: array<f32>;
@group(0) @binding(5) var<storage, read_write> st: array<f32>;
// bn_apply: x, st → y;  bn_backward_apply: x, g, st → gx
@group(0) @binding(1) var<storage, read> x: array<f32>;
@group(0) @binding(2) var<storage, read> st_in: array<f32>;
@group(0) @binding(3) var<storage, read_write> y: array<f32>;
@group(0) @binding(2) var<storage, read> g: array<f32>;
@group(0) @binding(3) var<storage, read> st_grad: array<f32>;
@group(0) @binding(4) var<storage, read_write> gx: array<f32>;

const WG: u32 = 256u;
const ZERO: u32 = 12u;

var<workgroup> red: array<vec2<f32>, WG>;

fn centre(slot: u32, c: u32) -> f32 {
    if slot == ZERO { return 0.0; }
    return st_sums[slot * k.c_total + c];
}

// One workgroup per channel of the chunk, over one sample's window.
@compute @workgroup_size(WG)
fn bn_sums(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_index) li: u32) {
    let cl = wg.x;
    let c = k.c0 + cl;
    let ca = centre(k.ca_slot, c);
    let cb = centre(k.cb_slot, c);
    var acc = vec2<f32>(0.0);
    for (var i = li; i < k.spatial; i += WG) {
        let at = cl * k.spatial + i;
        let da = a[k.base0 + at] - ca;
        acc += vec2<f32>(da, da * (b[k.base1 + at] - cb));
    }
    red[li] = acc;
    workgroupBarrier();
    for (var s = WG / 2u; s > 0u; s = s / 2u) {
        if li < s { red[li] += red[li + s]; }
        workgroupBarrier();
    }
    if li == 0u {
        if k.accumulate != 0u {
            st_sums[c] += red[0].x;
            st_sums[k.c_total + c] += red[0].y;
        } else {
            st_sums[c] = red[0].x;
            st_sums[k.c_total + c] = red[0].y;
        }
    }
}

fn slot(s: u32, c: u32) -> u32 {
    return s * k.c_total + c;
}

@compute @workgroup_size(64)
fn bn_finish(@builtin(global_invocation_id) gid: vec3<u32>) {
    let c = gid.x;
    if c >= k.c_total { return; }
    let m = k.count;
    switch k.mode {
        case 0u: { // inference: running statistics, the official sigma formula
            let mean = running_mean[c];
            let sigma = sqrt((running_var[c] + mean * mean) - mean * mean + k.eps);
            st[slot(2u, c)] = mean;
            st[slot(3u, c)] = sigma;
            st[slot(4u, c)] = gamma[c] / sigma;
            st[slot(5u, c)] = beta[c];
        }
        case 1u: { // training, after the first sums: the batch mean
            st[slot(2u, c)] = st[slot(0u, c)] / m;
        }
        case 2u: { // training, after the centred sums: biased variance, coefficients, running update
            let mean = st[slot(2u, c)];
            let variance = st[slot(1u, c)] / m;
            let sigma = sqrt(variance + k.eps);
            st[slot(3u, c)] = sigma;
            st[slot(4u, c)] = gamma[c] / sigma;
            st[slot(5u, c)] = beta[c];
            st[slot(8u, c)] = (1.0 - k.momentum) * running_mean[c] + k.momentum * mean;
            st[slot(9u, c)] = (1.0 - k.momentum) * running_var[c] + k.momentum * variance;
        }
        default: { // gradients, after sums of (g, x − mean): 3 inference, 4 training
            let sigma = st[slot(3u, c)];
            let sg = st[slot(0u, c)];
            let sgx = st[slot(1u, c)];
            st[slot(10u, c)] = sgx / sigma;
            st[slot(11u, c)] = sg;
            st[slot(4u, c)] = gamma[c] / sigma;
            let train = k.mode == 4u;
            st[slot(6u, c)] = select(0.0, sg / m, train);
            st[slot(7u, c)] = select(0.0, sgx / (sigma * sigma * m), train);
        }
    }
}

fn element(wg: vec3<u32>, nwg: vec3<u32>, li: u32) -> u32 {
    return (wg.x + wg.y * nwg.x) * WG + li;
}

@compute @workgroup_size(WG)
fn bn_apply(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
            @builtin(local_invocation_index) li: u32) {
    let i = element(wg, nwg, li);
    if i >= k.c_len * k.spatial { return; }
    let c = k.c0 + i / k.spatial;
    // Centred first, as the reference does: x·(γ/σ) + (β − mean·γ/σ) loses the digits of a channel
    // whose spread is small next to its mean (batch statistics of a few pixels).
    let centred = x[k.base0 + i] - st_in[2u * k.c_total + c];
    y[k.base2 + i] = centred * st_in[4u * k.c_total + c] + st_in[5u * k.c_total + c];
}

// gx = k1·(g − k2 − (x − mean)·k3)
@compute @workgroup_size(WG)
fn bn_backward_apply(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                     @builtin(local_invocation_index) li: u32) {
    let i = element(wg, nwg, li);
    if i >= k.c_len * k.spatial { return; }
    let c = k.c0 + i / k.spatial;
    let k1 = st_grad[4u * k.c_total + c];
    let k2 = st_grad[6u * k.c_total + c];
    let k3 = st_grad[7u * k.c_total + c];
    let centred = x[k.base0 + i] - st_grad[2u * k.c_total + c];
    gx[k.base2 + i] = k1 * (g[k.base1 + i] - k2 - centred * k3);
}
