// Direct (gather) convolution in 3D form, no bias; 2D convolutions run with depth 1.
//
// conv_forward:     y[n,o,P] = Σ_i Σ_k w[o,i,k] · x[n,i,P·s − p + k]        (weight (O, I, K…))
// conv_weight_grad: gw[a,b,k] += Σ_P small[n,a,P] · big[n,b,P·s − p + k]   (one sample per dispatch)
//
// Each dispatch binds one sample's channel chunk of every tensor; `accumulate` adds to the output
// instead of overwriting it, so chunks over the summed channels (or samples) chain exactly.
// conv_forward writes its chunk through up to three windows of `a_win` channels each (small_out,
// small_out1, small_out2): where one binding holds fewer channels than a register block (3 of
// GA-Net's 1/3-scale volumes at Middlebury size), the block still covers 8.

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
    a_win: u32, base_small1: u32, base_small2: u32,
    // conv_weight_grad: the rows (small_d · small_h flattened) this dispatch sums over.
    row0: u32, rows: u32,
}

@group(0) @binding(0) var<uniform> g: Geometry;
// conv_forward: big = input x (channels b), w = weight rows a0.., small = output y (channels a).
@group(0) @binding(1) var<storage, read> big: array<f32>;
@group(0) @binding(2) var<storage, read> w: array<f32>;
@group(0) @binding(3) var<storage, read_write> small_out: array<f32>;
@group(0) @binding(4) var<storage, read_write> small_out1: array<f32>;
@group(0) @binding(5) var<storage, read_write> small_out2: array<f32>;
// conv_weight_grad: small = output gradient (channels a), big = input (channels b), w = gradient rows a0...
@group(0) @binding(1) var<storage, read> small_in: array<f32>;
@group(0) @binding(2) var<storage, read> big_in: array<f32>;
@group(0) @binding(3) var<storage, read_write> gw: array<f32>;

const WG: u32 = 64u;
// Register block of conv_forward: OB (1–8) output channels × WB consecutive output columns. OB is
// set per pipeline to the channels a dispatch covers when fewer than 8 fit one binding (3 at
// Middlebury size): the unused rows are compiled away instead of computed.
override OB: u32 = 8u;
const WB: u32 = 8u;

fn linear(wg: vec3<u32>, n: vec3<u32>, li: u32) -> u32 {
    return (wg.x + wg.y * n.x) * WG + li;
}

// Input coordinate of output coordinate `o` and tap `k`, or -1 outside the input.
fn src(o: u32, k: u32, s: u32, pad: u32, size: u32) -> i32 {
    let v = i32(o * s + k) - i32(pad);
    return select(-1, v, v >= 0 && v < i32(size));
}

// x at column `iw` of a row, or 0 outside: a clamped load and a select, no branch.
fn x_at(row: u32, iw: i32) -> f32 {
    return select(0.0, big[row + u32(clamp(iw, 0, i32(g.big_w) - 1))], iw >= 0 && iw < i32(g.big_w));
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
    // Weight rows of the OB output channels; past the chunk they repeat the last one, and their
    // results are dropped.
    let o_stride = g.b_total * kvol;
    let w0 = min(o_first, g.a_len - 1u) * o_stride;
    let w1 = min(o_first + 1u, g.a_len - 1u) * o_stride;
    let w2 = min(o_first + 2u, g.a_len - 1u) * o_stride;
    let w3 = min(o_first + 3u, g.a_len - 1u) * o_stride;
    let w4 = min(o_first + 4u, g.a_len - 1u) * o_stride;
    let w5 = min(o_first + 5u, g.a_len - 1u) * o_stride;
    let w6 = min(o_first + 6u, g.a_len - 1u) * o_stride;
    let w7 = min(o_first + 7u, g.a_len - 1u) * o_stride;
    // Input column of output column ow0 + j at tap 0.
    let c0 = i32(ow0 * g.s_w) - i32(g.p_w);
    let sw = i32(g.s_w);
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
                let k_row = w_chan + (kd * g.k_h + kh) * g.k_w;
                for (var kw = 0u; kw < g.k_w; kw++) {
                    let c = c0 + i32(kw);
                    let xv = vec4<f32>(x_at(row, c), x_at(row, c + sw), x_at(row, c + 2 * sw), x_at(row, c + 3 * sw));
                    let xu = vec4<f32>(x_at(row, c + 4 * sw), x_at(row, c + 5 * sw), x_at(row, c + 6 * sw), x_at(row, c + 7 * sw));
                    let k = k_row + kw;
                    let v0 = w[w0 + k];
                    a0 += v0 * xv;
                    b0 += v0 * xu;
                    if OB > 1u {
                        let v1 = w[w1 + k];
                        a1 += v1 * xv;
                        b1 += v1 * xu;
                    }
                    if OB > 2u {
                        let v2 = w[w2 + k];
                        a2 += v2 * xv;
                        b2 += v2 * xu;
                    }
                    if OB > 3u {
                        let v3 = w[w3 + k];
                        a3 += v3 * xv;
                        b3 += v3 * xu;
                    }
                    if OB > 4u {
                        let v4 = w[w4 + k];
                        a4 += v4 * xv;
                        b4 += v4 * xu;
                    }
                    if OB > 5u {
                        let v5 = w[w5 + k];
                        a5 += v5 * xv;
                        b5 += v5 * xu;
                    }
                    if OB > 6u {
                        let v6 = w[w6 + k];
                        a6 += v6 * xv;
                        b6 += v6 * xu;
                    }
                    if OB > 7u {
                        let v7 = w[w7 + k];
                        a7 += v7 * xv;
                        b7 += v7 * xu;
                    }
                }
            }
        }
    }
    let small_slab = g.small_d * g.small_h * g.small_w;
    let lo = array<vec4<f32>, 8>(a0, a1, a2, a3, a4, a5, a6, a7);
    let hi = array<vec4<f32>, 8>(b0, b1, b2, b3, b4, b5, b6, b7);
    for (var oo = 0u; oo < OB; oo++) {
        let o = o_first + oo;
        if o >= g.a_len { break; }
        let win = o / g.a_win;
        let at = (o - win * g.a_win) * small_slab + (od * g.small_h + oh) * g.small_w + ow0;
        for (var j = 0u; j < WB; j++) {
            if ow0 + j < g.small_w {
                store(win, at + j, select(hi[oo][j % 4u], lo[oo][j % 4u], j < 4u));
            }
        }
    }
}

// conv_forward as a workgroup-tiled implicit GEMM, for discrete GPUs: a workgroup computes TM
// output channels × TN output positions (flattened over d, h, w), stepping through the reduction
// (input channel, tap) TK at a time; each step stages the TM × TK weights and the TK × TN gathered
// inputs in workgroup memory, so that every value loaded from memory feeds TM or TN FMAs. An
// invocation holds 4 channels × 8 positions, strided by 8 so that neighbours read neighbouring
// words. `total` counts invocations: 64 per tile.
const TM: u32 = 32u;
const TN: u32 = 64u;
const TK: u32 = 8u;
var<workgroup> w_tile: array<f32, 256>;  // [TK][TM]
var<workgroup> x_tile: array<f32, 512>;  // [TK][TN]

@compute @workgroup_size(WG)
fn conv_forward_tiled(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                      @builtin(local_invocation_index) li: u32) {
    // The whole workgroup leaves or stays (the barriers below need all of it).
    let tile = wg.x + wg.y * nwg.x;
    if tile * WG >= g.total { return; }
    let small_slab = g.small_d * g.small_h * g.small_w;
    let n_tiles = (small_slab + TN - 1u) / TN;
    let m0 = (tile / n_tiles) * TM;
    let n0 = (tile % n_tiles) * TN;
    let kvol = g.k_d * g.k_h * g.k_w;
    let big_slab = g.big_d * g.big_h * g.big_w;
    let depth = g.b_len * kvol;
    // The position this invocation gathers for every step: column li of the input tile.
    let p = n0 + li;
    let p_in = p < small_slab;
    let ow = p % g.small_w;
    let oh = (p / g.small_w) % g.small_h;
    let od = p / (g.small_w * g.small_h);
    let tm = li / 8u;
    let tn = li % 8u;
    var acc: array<vec4<f32>, 8>;
    for (var k0 = 0u; k0 < depth; k0 += TK) {
        // Weights: element e = li + 64·q of the tile is channel e / TK, reduction index e % TK.
        for (var q = 0u; q < 4u; q++) {
            let e = li + WG * q;
            let m = m0 + e / TK;
            let kk = k0 + e % TK;
            var v = 0.0;
            if m < g.a_len && kk < depth {
                let i = kk / kvol;
                v = w[g.base_w + m * g.b_total * kvol + (g.b0 + i) * kvol + kk % kvol];
            }
            w_tile[(e % TK) * TM + e / TK] = v;
        }
        for (var q = 0u; q < TK; q++) {
            let kk = k0 + q;
            var v = 0.0;
            if p_in && kk < depth {
                let i = kk / kvol;
                let tap = kk % kvol;
                let id = src(od, tap / (g.k_h * g.k_w), g.s_d, g.p_d, g.big_d);
                let ih = src(oh, (tap / g.k_w) % g.k_h, g.s_h, g.p_h, g.big_h);
                let iw = src(ow, tap % g.k_w, g.s_w, g.p_w, g.big_w);
                if id >= 0 && ih >= 0 && iw >= 0 {
                    v = big[g.base_big + i * big_slab + (u32(id) * g.big_h + u32(ih)) * g.big_w + u32(iw)];
                }
            }
            x_tile[q * TN + li] = v;
        }
        workgroupBarrier();
        for (var q = 0u; q < TK; q++) {
            let wv = vec4<f32>(w_tile[q * TM + tm], w_tile[q * TM + tm + 8u], w_tile[q * TM + tm + 16u],
                               w_tile[q * TM + tm + 24u]);
            for (var j = 0u; j < 8u; j++) {
                acc[j] += wv * x_tile[q * TN + tn + 8u * j];
            }
        }
        workgroupBarrier();
    }
    for (var c = 0u; c < 4u; c++) {
        let o = m0 + tm + 8u * c;
        if o >= g.a_len { break; }
        let win = o / g.a_win;
        for (var j = 0u; j < 8u; j++) {
            let pos = n0 + tn + 8u * j;
            if pos < small_slab {
                store(win, (o - win * g.a_win) * small_slab + pos, acc[j][c]);
            }
        }
    }
}

// Writes (or, when accumulating, adds) `v` at element `at` of output window `win`.
fn store(win: u32, at: u32, v: f32) {
    let keep = g.accumulate != 0u;
    if win == 0u {
        let i = g.base_small + at;
        small_out[i] = v + select(0.0, small_out[i], keep);
    } else if win == 1u {
        let i = g.base_small1 + at;
        small_out1[i] = v + select(0.0, small_out1[i], keep);
    } else {
        let i = g.base_small2 + at;
        small_out2[i] = v + select(0.0, small_out2[i], keep);
    }
}

// One invocation per (a, b, kd, kh) computes the k_w (≤ 8) taps of that row of the kernel, summed
// over rows row0..row0 + rows of the output (later dispatches add the other rows).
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
    for (var r = g.row0; r < g.row0 + g.rows; r++) {
        let sd = r / g.small_h;
        let sh = r % g.small_h;
        let bd = src(sd, kd, g.s_d, g.p_d, g.big_d);
        let bh = src(sh, kh, g.s_h, g.p_h, g.big_h);
        if bd < 0 || bh < 0 { continue; }
        let s_row = g.base_small + a * small_slab + r * g.small_w;
        let b_row = g.base_big + b * big_slab + (u32(bd) * g.big_h + u32(bh)) * g.big_w;
        for (var sw = 0u; sw < g.small_w; sw++) {
            let sv = small_in[s_row + sw];
            for (var kw = 0u; kw < g.k_w; kw++) {
                let bw = src(sw, kw, g.s_w, g.p_w, g.big_w);
                if bw >= 0 { acc[kw] += sv * big_in[b_row + u32(bw)]; }
            }
        }
    }
    let kvol = g.k_d * g.k_h * g.k_w;
    let at = g.base_w + (a * g.b_total + g.b0 + b) * kvol + (kd * g.k_h + kh) * g.k_w;
    for (var kw = 0u; kw < g.k_w; kw++) {
        gw[at + kw] = acc[kw] + select(0.0, gw[at + kw], g.accumulate != 0u);
    }
}

// conv_weight_grad for CPU adapters (lavapipe), kernel widths up to 4: one invocation per
// (AB channels a, BB channels b, kd, kh), four output columns at a time, so that the 4·AB values
// of `small` and 4·BB·k_w of `big` loaded each time feed 4·AB·BB·k_w FMAs (4.8 a load at k_w = 3),
// where the per-tap kernel above feeds k_w with k_w + 1 loads. It has AB·BB times fewer
// invocations, which a CPU's few SIMD lanes do not miss.
const AB: u32 = 8u;
const BB: u32 = 4u;

// big_in at column `c` of a row, or 0 outside.
fn big_at(row: u32, c: i32) -> f32 {
    return select(0.0, big_in[row + u32(clamp(c, 0, i32(g.big_w) - 1))], c >= 0 && c < i32(g.big_w));
}

// small_in at columns sw..sw + 3 of a row, 0 past its end.
fn small4(row: u32, sw: u32) -> vec4<f32> {
    let last = g.small_w - 1u;
    let v = vec4<f32>(small_in[row + min(sw, last)], small_in[row + min(sw + 1u, last)],
                      small_in[row + min(sw + 2u, last)], small_in[row + min(sw + 3u, last)]);
    return select(vec4<f32>(0.0), v, sw + vec4<u32>(0u, 1u, 2u, 3u) < vec4<u32>(g.small_w));
}

// big_in at columns c, c + s, c + 2s, c + 3s of a row.
fn big4(row: u32, c: i32) -> vec4<f32> {
    let s = i32(g.s_w);
    return vec4<f32>(big_at(row, c), big_at(row, c + s), big_at(row, c + 2 * s), big_at(row, c + 3 * s));
}

// The k_w (≤ 4) taps' products of the small columns `v` with the big columns x0..x3.
fn taps(v: vec4<f32>, x0: vec4<f32>, x1: vec4<f32>, x2: vec4<f32>, x3: vec4<f32>) -> vec4<f32> {
    var t = vec4<f32>(dot(v, x0), 0.0, 0.0, 0.0);
    if g.k_w > 1u { t.y = dot(v, x1); }
    if g.k_w > 2u { t.z = dot(v, x2); }
    if g.k_w > 3u { t.w = dot(v, x3); }
    return t;
}

@compute @workgroup_size(WG)
fn conv_weight_grad_blocked(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                            @builtin(local_invocation_index) li: u32) {
    let idx = linear(wg, nwg, li);
    if idx >= g.total { return; }
    var r = idx;
    let kh = r % g.k_h; r = r / g.k_h;
    let kd = r % g.k_d; r = r / g.k_d;
    let b_blocks = (g.b_len + BB - 1u) / BB;
    let b_first = (r % b_blocks) * BB; r = r / b_blocks;
    let a_first = r * AB;
    let small_slab = g.small_d * g.small_h * g.small_w;
    let big_slab = g.big_d * g.big_h * g.big_w;
    // Rows of the AB channels a and BB channels b; past the chunk they repeat the last one, and
    // are not written.
    var s: array<u32, AB>;
    for (var j = 0u; j < AB; j++) {
        s[j] = g.base_small + min(a_first + j, g.a_len - 1u) * small_slab;
    }
    var bs: array<u32, BB>;
    for (var q = 0u; q < BB; q++) {
        bs[q] = g.base_big + min(b_first + q, g.b_len - 1u) * big_slab;
    }
    // e[j * BB + q][kw]: channels a_first + j and b_first + q, tap kw.
    var e: array<vec4<f32>, AB * BB>;
    for (var r = g.row0; r < g.row0 + g.rows; r++) {
        let bd = src(r / g.small_h, kd, g.s_d, g.p_d, g.big_d);
        let bh = src(r % g.small_h, kh, g.s_h, g.p_h, g.big_h);
        if bd < 0 || bh < 0 { continue; }
        let s_row = r * g.small_w;
        let b_row = (u32(bd) * g.big_h + u32(bh)) * g.big_w;
        for (var sw = 0u; sw < g.small_w; sw += 4u) {
            let c = i32(sw * g.s_w) - i32(g.p_w);
            var x: array<array<vec4<f32>, 4>, BB>;
            for (var q = 0u; q < BB; q++) {
                x[q][0] = big4(bs[q] + b_row, c);
                if g.k_w > 1u { x[q][1] = big4(bs[q] + b_row, c + 1); }
                if g.k_w > 2u { x[q][2] = big4(bs[q] + b_row, c + 2); }
                if g.k_w > 3u { x[q][3] = big4(bs[q] + b_row, c + 3); }
            }
            for (var j = 0u; j < AB; j++) {
                let v = small4(s[j] + s_row, sw);
                for (var q = 0u; q < BB; q++) {
                    e[j * BB + q] += taps(v, x[q][0], x[q][1], x[q][2], x[q][3]);
                }
            }
        }
    }
    let kvol = g.k_d * g.k_h * g.k_w;
    for (var j = 0u; j < AB; j++) {
        let a = a_first + j;
        if a >= g.a_len { break; }
        for (var q = 0u; q < BB; q++) {
            let b = b_first + q;
            if b >= g.b_len { break; }
            let at = g.base_w + (a * g.b_total + g.b0 + b) * kvol + (kd * g.k_h + kh) * g.k_w;
            for (var kw = 0u; kw < g.k_w; kw++) {
                gw[at + kw] = e[j * BB + q][kw] + select(0.0, gw[at + kw], g.accumulate != 0u);
            }
        }
    }
}
