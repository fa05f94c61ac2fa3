// Transposed convolution as stride-1 phase (sub-pixel) convolutions: each output gathers only the
// taps of its phase, k ≡ (Q + p) mod s, so nothing is scattered and nothing is wasted.
//
// conv_transpose_forward: y[n,o,Q] = Σ_i Σ_{k: Q+p−k ≡ 0 (mod s)} x[n,i,(Q+p−k)/s] · w[i,o,k]
// (weight (I, O, K…) as PyTorch's ConvTranspose; the same kernel is the input gradient of a
// convolution, whose weight (O, I, K…) has that layout seen from the output gradient's side.)

struct Geometry {
    in_total: u32, out_total: u32,
    i0: u32, i_len: u32,
    o0: u32, o_len: u32,
    in_d: u32, in_h: u32, in_w: u32,
    out_d: u32, out_h: u32, out_w: u32,
    k_d: u32, k_h: u32, k_w: u32,
    s_d: u32, s_h: u32, s_w: u32,
    p_d: u32, p_h: u32, p_w: u32,
    base_x: u32, base_w: u32, base_y: u32,
    accumulate: u32,
    total: u32,
}

@group(0) @binding(0) var<uniform> g: Geometry;
@group(0) @binding(1) var<storage, read> x: array<f32>;
@group(0) @binding(2) var<storage, read> w: array<f32>;
@group(0) @binding(3) var<storage, read_write> y: array<f32>;

const WG: u32 = 64u;
const OB: u32 = 4u;

// First tap of the phase of output coordinate `q` along one axis.
fn first_tap(q: u32, s: u32, pad: u32) -> u32 {
    return (q + pad) % s;
}

// Input coordinate that tap `k` of output `q` reads, or -1.
fn source(q: u32, k: u32, s: u32, pad: u32, size: u32) -> i32 {
    let v = i32(q + pad) - i32(k);
    if v < 0 { return -1; }
    let r = v / i32(s);
    return select(-1, r, r < i32(size));
}

@compute @workgroup_size(WG)
fn conv_transpose_forward(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                          @builtin(local_invocation_index) li: u32) {
    let idx = (wg.x + wg.y * nwg.x) * WG + li;
    if idx >= g.total { return; }
    var r = idx;
    let qw = r % g.out_w; r = r / g.out_w;
    let qh = r % g.out_h; r = r / g.out_h;
    let qd = r % g.out_d; r = r / g.out_d;
    let o_first = r * OB;
    let kvol = g.k_d * g.k_h * g.k_w;
    let in_slab = g.in_d * g.in_h * g.in_w;
    var acc = vec4<f32>(0.0);
    for (var i = 0u; i < g.i_len; i++) {
        let x_chan = g.base_x + i * in_slab;
        let w_chan = g.base_w + i * g.out_total * kvol;
        for (var kd = first_tap(qd, g.s_d, g.p_d); kd < g.k_d; kd += g.s_d) {
            let id = source(qd, kd, g.s_d, g.p_d, g.in_d);
            if id < 0 { continue; }
            for (var kh = first_tap(qh, g.s_h, g.p_h); kh < g.k_h; kh += g.s_h) {
                let ih = source(qh, kh, g.s_h, g.p_h, g.in_h);
                if ih < 0 { continue; }
                for (var kw = first_tap(qw, g.s_w, g.p_w); kw < g.k_w; kw += g.s_w) {
                    let iw = source(qw, kw, g.s_w, g.p_w, g.in_w);
                    if iw < 0 { continue; }
                    let xv = x[x_chan + (u32(id) * g.in_h + u32(ih)) * g.in_w + u32(iw)];
                    let k = (kd * g.k_h + kh) * g.k_w + kw;
                    for (var oo = 0u; oo < OB; oo++) {
                        let o = o_first + oo;
                        if o < g.o_len {
                            acc[oo] += xv * w[w_chan + (g.o0 + o) * kvol + k];
                        }
                    }
                }
            }
        }
    }
    let out_slab = g.out_d * g.out_h * g.out_w;
    for (var oo = 0u; oo < OB; oo++) {
        let o = o_first + oo;
        if o >= g.o_len { break; }
        let at = g.base_y + o * out_slab + (qd * g.out_h + qh) * g.out_w + qw;
        y[at] = acc[oo] + select(0.0, y[at], g.accumulate != 0u);
    }
}
