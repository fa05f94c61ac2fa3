// Direct (gather) convolution in 3D form, no bias; 2D convolutions run with depth 1.
//
// conv_forward:     y[n,o,P] = Σ_i Σ_k w[o,i,k] · x[n,i,P·s − p + k]        (weight (O, I, K…))
// conv_weight_grad: gw[a,b,k] += Σ_P small[n,a,P] · big[n,b,P·s − p + k]   (one sample per dispatch)
//
// Each dispatch binds one sample's channel chunk of every tensor; `accumulate` adds to the output
// instead of overwriting it, so chunks over the summed channels (or samples) chain exactly.

struct Geometry {
    // Channel counts of the whole tensors (weight strides) and the chunks this dispatch covers.
    a_total: u32, b_total: u32,
    a0: u32, a_len: u32,
    b0: u32, b_len: u32,
    small_d: u32, small_h: u32, small_w: u32,
    big_d: u32, big_h: u32, big_w: u32,
    k_d: u32, k_h: u32, k_w: u32,
    s_d: u32, s_h: u32, s_w: u32,
    p_d: u32, p_h: u32, p_w: u32,
    base_big: u32, base_w: u32, base_small: u32,
    accumulate: u32,
    total: u32,
}

@group(0) @binding(0) var<uniform> g: Geometry;
// conv_forward: big = input x (channels b), w = weight rows a0.., small = output y (channels a).
@group(0) @binding(1) var<storage, read> big: array<f32>;
@group(0) @binding(2) var<storage, read> w: array<f32>;
@group(0) @binding(3) var<storage, read_write> small_out: array<f32>;
// conv_weight_grad: small = output gradient (channels a), big = input (channels b), w = gradient rows a0...
@group(0) @binding(1) var<storage, read> small_in: array<f32>;
@group(0) @binding(2) var<storage, read> big_in: array<f32>;
@group(0) @binding(3) var<storage, read_write> gw: array<f32>;

const WG: u32 = 64u;
// Register block of conv_forward: OB output channels × WB consecutive output columns.
const OB: u32 = 4u;
const WB: u32 = 4u;

fn linear(wg: vec3<u32>, n: vec3<u32>, li: u32) -> u32 {
    return (wg.x + wg.y * n.x) * WG + li;
}

// Input coordinate of output coordinate `o` and tap `k`, or -1 outside the input.
fn src(o: u32, k: u32, s: u32, pad: u32, size: u32) -> i32 {
    let v = i32(o * s + k) - i32(pad);
    return select(-1, v, v >= 0 && v < i32(size));
}

@compute @workgroup_size(WG)
fn conv_forward(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                @builtin(local_invocation_index) li: u32) {
    let idx = linear(wg, nwg, li);
    if idx >= g.total { return; }
    let wblocks = (g.small_w + WB - 1u) / WB;
    var r = idx;
    let ow0 = (r % wblocks) * WB; r = r / wblocks;
    let oh = r % g.small_h; r = r / g.small_h;
    let od = r % g.small_d; r = r / g.small_d;
    let o_first = r * OB;
    let kvol = g.k_d * g.k_h * g.k_w;
    let big_slab = g.big_d * g.big_h * g.big_w;
    var acc: array<vec4<f32>, OB>;
    for (var i = 0u; i < g.b_len; i++) {
        let x_chan = g.base_big + i * big_slab;
        let w_chan = g.base_w + (g.b0 + i) * kvol;
        for (var kd = 0u; kd < g.k_d; kd++) {
            let id = src(od, kd, g.s_d, g.p_d, g.big_d);
            if id < 0 { continue; }
            for (var kh = 0u; kh < g.k_h; kh++) {
                let ih = src(oh, kh, g.s_h, g.p_h, g.big_h);
                if ih < 0 { continue; }
                let row = x_chan + (u32(id) * g.big_h + u32(ih)) * g.big_w;
                for (var kw = 0u; kw < g.k_w; kw++) {
                    var xv = vec4<f32>(0.0);
                    for (var j = 0u; j < WB; j++) {
                        let iw = src(ow0 + j, kw, g.s_w, g.p_w, g.big_w);
                        if iw >= 0 && ow0 + j < g.small_w { xv[j] = big[row + u32(iw)]; }
                    }
                    let k = (kd * g.k_h + kh) * g.k_w + kw;
                    for (var oo = 0u; oo < OB; oo++) {
                        let o = o_first + oo;
                        if o < g.a_len {
                            acc[oo] += w[w_chan + o * g.b_total * kvol + k] * xv;
                        }
                    }
                }
            }
        }
    }
    let small_slab = g.small_d * g.small_h * g.small_w;
    for (var oo = 0u; oo < OB; oo++) {
        let o = o_first + oo;
        if o >= g.a_len { break; }
        let at = g.base_small + o * small_slab + (od * g.small_h + oh) * g.small_w + ow0;
        for (var j = 0u; j < WB; j++) {
            if ow0 + j < g.small_w {
                small_out[at + j] = acc[oo][j] + select(0.0, small_out[at + j], g.accumulate != 0u);
            }
        }
    }
}

// One invocation per (a, b, kd, kh) computes the k_w (≤ 8) taps of that row of the kernel.
@compute @workgroup_size(WG)
fn conv_weight_grad(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                    @builtin(local_invocation_index) li: u32) {
    let idx = linear(wg, nwg, li);
    if idx >= g.total { return; }
    var r = idx;
    let kh = r % g.k_h; r = r / g.k_h;
    let kd = r % g.k_d; r = r / g.k_d;
    let b = r % g.b_len; r = r / g.b_len;
    let a = r;
    let small_slab = g.small_d * g.small_h * g.small_w;
    let big_slab = g.big_d * g.big_h * g.big_w;
    var acc: array<f32, 8>;
    for (var sd = 0u; sd < g.small_d; sd++) {
        let bd = src(sd, kd, g.s_d, g.p_d, g.big_d);
        if bd < 0 { continue; }
        for (var sh = 0u; sh < g.small_h; sh++) {
            let bh = src(sh, kh, g.s_h, g.p_h, g.big_h);
            if bh < 0 { continue; }
            let s_row = g.base_small + a * small_slab + (sd * g.small_h + sh) * g.small_w;
            let b_row = g.base_big + b * big_slab + (u32(bd) * g.big_h + u32(bh)) * g.big_w;
            for (var sw = 0u; sw < g.small_w; sw++) {
                let sv = small_in[s_row + sw];
                for (var kw = 0u; kw < g.k_w; kw++) {
                    let bw = src(sw, kw, g.s_w, g.p_w, g.big_w);
                    if bw >= 0 { acc[kw] += sv * big_in[b_row + u32(bw)]; }
                }
            }
        }
    }
    let kvol = g.k_d * g.k_h * g.k_w;
    let at = g.base_w + (a * g.b_total + g.b0 + b) * kvol + (kd * g.k_h + kh) * g.k_w;
    for (var kw = 0u; kw < g.k_w; kw++) {
        gw[at + kw] = acc[kw] + select(0.0, gw[at + kw], g.accumulate != 0u);
    }
}
