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
    // Output channels per window: a dispatch writes through up to three (y, y1, y2), so that a
    // register block covers 8 channels where one binding holds fewer.
    o_win: u32, base_y1: u32, base_y2: u32,
}

@group(0) @binding(0) var<uniform> g: Geometry;
@group(0) @binding(1) var<storage, read> x: array<f32>;
@group(0) @binding(2) var<storage, read> w: array<f32>;
@group(0) @binding(3) var<storage, read_write> y: array<f32>;
@group(0) @binding(4) var<storage, read_write> y1: array<f32>;
@group(0) @binding(5) var<storage, read_write> y2: array<f32>;

const WG: u32 = 64u;
// Register block: OB (1–8) output channels × WB output columns of one phase (q, q + s, q + 2s, …),
// which share their taps and read WB consecutive input columns. OB is set per pipeline to the
// channels a dispatch covers when fewer than 8 fit one binding. The accumulators are named
// variables, not an array: LLVM (lavapipe) keeps those in registers, an indexed array in memory.
override OB: u32 = 8u;
const WB: u32 = 8u;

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

// x at input column `c` of a row, or 0 outside.
fn x_at(row: u32, c: i32) -> f32 {
    return select(0.0, x[row + u32(clamp(c, 0, i32(g.in_w) - 1))], c >= 0 && c < i32(g.in_w));
}

@compute @workgroup_size(WG)
fn conv_transpose_forward(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                          @builtin(local_invocation_index) li: u32) {
    let idx = (wg.x + wg.y * nwg.x) * WG + li;
    if idx >= g.total { return; }
    // Output columns per phase, rounded up to whole blocks.
    let blocks = ((g.out_w + g.s_w - 1u) / g.s_w + WB - 1u) / WB;
    var r = idx;
    let jb = r % blocks; r = r / blocks;
    let phase = r % g.s_w; r = r / g.s_w;
    let qh = r % g.out_h; r = r / g.out_h;
    let qd = r % g.out_d; r = r / g.out_d;
    let o_first = r * OB;
    let q0 = phase + g.s_w * jb * WB;
    let kvol = g.k_d * g.k_h * g.k_w;
    let in_slab = g.in_d * g.in_h * g.in_w;
    // Weight columns of the OB output channels; past the chunk they repeat the last one, and
    // their results are dropped.
    let last = g.o_len - 1u;
    let w0 = (g.o0 + min(o_first, last)) * kvol;
    let w1 = (g.o0 + min(o_first + 1u, last)) * kvol;
    let w2 = (g.o0 + min(o_first + 2u, last)) * kvol;
    let w3 = (g.o0 + min(o_first + 3u, last)) * kvol;
    let w4 = (g.o0 + min(o_first + 4u, last)) * kvol;
    let w5 = (g.o0 + min(o_first + 5u, last)) * kvol;
    let w6 = (g.o0 + min(o_first + 6u, last)) * kvol;
    let w7 = (g.o0 + min(o_first + 7u, last)) * kvol;
    var a0 = vec4<f32>(0.0);
    var b0 = vec4<f32>(0.0);
    var a1 = vec4<f32>(0.0);
    var b1 = vec4<f32>(0.0);
    var a2 = vec4<f32>(0.0);
    var b2 = vec4<f32>(0.0);
    var a3 = vec4<f32>(0.0);
    var b3 = vec4<f32>(0.0);
    var a4 = vec4<f32>(0.0);
    var b4 = vec4<f32>(0.0);
    var a5 = vec4<f32>(0.0);
    var b5 = vec4<f32>(0.0);
    var a6 = vec4<f32>(0.0);
    var b6 = vec4<f32>(0.0);
    var a7 = vec4<f32>(0.0);
    var b7 = vec4<f32>(0.0);
    for (var i = 0u; i < g.i_len; i++) {
        let x_chan = g.base_x + i * in_slab;
        let w_chan = g.base_w + i * g.out_total * kvol;
        for (var kd = first_tap(qd, g.s_d, g.p_d); kd < g.k_d; kd += g.s_d) {
            let id = source(qd, kd, g.s_d, g.p_d, g.in_d);
            if id < 0 { continue; }
            for (var kh = first_tap(qh, g.s_h, g.p_h); kh < g.k_h; kh += g.s_h) {
                let ih = source(qh, kh, g.s_h, g.p_h, g.in_h);
                if ih < 0 { continue; }
                let row = x_chan + (u32(id) * g.in_h + u32(ih)) * g.in_w;
                for (var kw = first_tap(phase, g.s_w, g.p_w); kw < g.k_w; kw += g.s_w) {
                    // (q0 + p − kw) is a multiple of s: the input column of the block's first output.
                    let c = (i32(q0 + g.p_w) - i32(kw)) / i32(g.s_w);
                    let xv = vec4<f32>(x_at(row, c), x_at(row, c + 1), x_at(row, c + 2), x_at(row, c + 3));
                    let xu = vec4<f32>(x_at(row, c + 4), x_at(row, c + 5), x_at(row, c + 6), x_at(row, c + 7));
                    let k = w_chan + (kd * g.k_h + kh) * g.k_w + kw;
                    let v0 = w[k + w0];
                    a0 += v0 * xv;
                    b0 += v0 * xu;
                    if OB > 1u {
                        let v1 = w[k + w1];
                        a1 += v1 * xv;
                        b1 += v1 * xu;
                    }
                    if OB > 2u {
                        let v2 = w[k + w2];
                        a2 += v2 * xv;
                        b2 += v2 * xu;
                    }
                    if OB > 3u {
                        let v3 = w[k + w3];
                        a3 += v3 * xv;
                        b3 += v3 * xu;
                    }
                    if OB > 4u {
                        let v4 = w[k + w4];
                        a4 += v4 * xv;
                        b4 += v4 * xu;
                    }
                    if OB > 5u {
                        let v5 = w[k + w5];
                        a5 += v5 * xv;
                        b5 += v5 * xu;
                    }
                    if OB > 6u {
                        let v6 = w[k + w6];
                        a6 += v6 * xv;
                        b6 += v6 * xu;
                    }
                    if OB > 7u {
                        let v7 = w[k + w7];
                        a7 += v7 * xv;
                        b7 += v7 * xu;
                    }
                }
            }
        }
    }
    let out_slab = g.out_d * g.out_h * g.out_w;
    let lo = array<vec4<f32>, 8>(a0, a1, a2, a3, a4, a5, a6, a7);
    let hi = array<vec4<f32>, 8>(b0, b1, b2, b3, b4, b5, b6, b7);
    for (var oo = 0u; oo < OB; oo++) {
        let o = o_first + oo;
        if o >= g.o_len { break; }
        let win = o / g.o_win;
        let row = (o - win * g.o_win) * out_slab + (qd * g.out_h + qh) * g.out_w;
        for (var j = 0u; j < WB; j++) {
            let q = q0 + j * g.s_w;
            if q < g.out_w {
                store(win, row + q, select(hi[oo][j % 4u], lo[oo][j % 4u], j < 4u));
            }
        }
    }
}

// Writes (or, when accumulating, adds) `v` at element `at` of output window `win`.
fn store(win: u32, at: u32, v: f32) {
    let keep = g.accumulate != 0u;
    if win == 0u {
        let i = g.base_y + at;
        y[i] = v + select(0.0, y[i], keep);
    } else if win == 1u {
        let i = g.base_y1 + at;
        y1[i] = v + select(0.0, y1[i], keep);
    } else {
        let i = g.base_y2 + at;
        y2[i] = v + select(0.0, y2[i], keep);
    }
}
