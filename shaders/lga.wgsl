// Local guided aggregation (see gastereo_ref::lga) on one sample or one strip of rows:
// x (D, H, W), filters (75, H, W) owned by the output pixel, taps outside the volume read the centre.

struct Lga {
    d: u32, h: u32, w: u32,
    base0: u32, base1: u32, base2: u32,
}

@group(0) @binding(0) var<uniform> g: Lga;
// lga_forward: x, filters → y; lga_backward_data: gy, filters → gx; lga_backward_filter: x, gy → gf.
@group(0) @binding(1) var<storage, read> in1: array<f32>;
@group(0) @binding(2) var<storage, read> in2: array<f32>;
@group(0) @binding(3) var<storage, read_write> out3: array<f32>;

const WG: u32 = 64u;

fn linear(wg: vec3<u32>, nwg: vec3<u32>, li: u32) -> u32 {
    return (wg.x + wg.y * nwg.x) * WG + li;
}

// in1 (x, or gy for lga_backward_data) at plane `d` (< D) and pixel `q` of the bound sample.
fn x_at(d: u32, q: u32) -> f32 {
    return in1[g.base0 + d * g.h * g.w + q];
}

// The pixel and the first of the 8 disparities of an invocation of lga_forward or
// lga_backward_data, and in1 at the pixel on those 8 planes (clamped to the last plane: the
// outputs past D are not written).
struct Block {
    valid: bool,
    pix: u32,
    d0: u32,
    y: i32,
    x: i32,
    lo: vec4<f32>,
    hi: vec4<f32>,
}

fn block_of(idx: u32) -> Block {
    let hw = g.h * g.w;
    let pix = idx % hw;
    let d0 = (idx / hw) * 8u;
    let valid = idx < ((g.d + 7u) / 8u) * hw;
    // Invalid invocations read plane 0 only and return.
    let last = select(0u, g.d - 1u, valid);
    let lo = vec4<f32>(x_at(min(d0, last), pix), x_at(min(d0 + 1u, last), pix), x_at(min(d0 + 2u, last), pix),
                       x_at(min(d0 + 3u, last), pix));
    let hi = vec4<f32>(x_at(min(d0 + 4u, last), pix), x_at(min(d0 + 5u, last), pix), x_at(min(d0 + 6u, last), pix),
                       x_at(min(d0 + 7u, last), pix));
    return Block(valid, pix, select(0u, d0, valid), i32(pix / g.w), i32(pix % g.w), lo, hi);
}

// lga_forward: an invocation per (pixel, 8 consecutive disparities). The pixel's 75 filter
// values are loaded once for the 8 outputs, and each of the 25 spatial taps loads 10 consecutive
// planes of its column, which the 8 outputs share (3 disparity taps each): 13 loads for 24 FMAs,
// where one output per invocation made 150 loads for 75. Named accumulators, as in conv.wgsl,
// stay in registers on lavapipe.
@compute @workgroup_size(WG)
fn lga_forward(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
               @builtin(local_invocation_index) li: u32) {
    let b = block_of(linear(wg, nwg, li));
    if !b.valid { return; }
    let hw = g.h * g.w;
    let pix = b.pix;
    let d0 = b.d0;
    let y = b.y;
    let x = b.x;
    let last = g.d - 1u;
    var a0 = 0.0; var a1 = 0.0; var a2 = 0.0; var a3 = 0.0;
    var a4 = 0.0; var a5 = 0.0; var a6 = 0.0; var a7 = 0.0;
    for (var s = 0u; s < 25u; s++) {
        let qy = y + i32(s / 5u) - 2;
        let qx = x + i32(s % 5u) - 2;
        // A tap outside the plane reads the centre, for all three disparity taps.
        let outside = qy < 0 || qy >= i32(g.h) || qx < 0 || qx >= i32(g.w);
        let q = u32(clamp(qy, 0, i32(g.h) - 1)) * g.w + u32(clamp(qx, 0, i32(g.w) - 1));
        let wm = in2[g.base1 + s * hw + pix];
        let w0 = in2[g.base1 + (25u + s) * hw + pix];
        let wp = in2[g.base1 + (50u + s) * hw + pix];
        let ws = wm + w0 + wp;
        // v_i is plane d0 − 1 + i. Past either end of D only one output that is written reads
        // it (v0 as output 0's d − 1 when d0 = 0, v_i as output i − 2's d + 1 when that is the
        // last plane), so it holds that output's centre.
        let v0 = select(b.lo.x, x_at(max(d0, 1u) - 1u, q), d0 > 0u);
        let v1 = x_at(d0, q);
        let v2 = select(b.lo.x, x_at(min(d0 + 1u, last), q), d0 + 1u < g.d);
        let v3 = select(b.lo.y, x_at(min(d0 + 2u, last), q), d0 + 2u < g.d);
        let v4 = select(b.lo.z, x_at(min(d0 + 3u, last), q), d0 + 3u < g.d);
        let v5 = select(b.lo.w, x_at(min(d0 + 4u, last), q), d0 + 4u < g.d);
        let v6 = select(b.hi.x, x_at(min(d0 + 5u, last), q), d0 + 5u < g.d);
        let v7 = select(b.hi.y, x_at(min(d0 + 6u, last), q), d0 + 6u < g.d);
        let v8 = select(b.hi.z, x_at(min(d0 + 7u, last), q), d0 + 7u < g.d);
        let v9 = select(b.hi.w, x_at(min(d0 + 8u, last), q), d0 + 8u < g.d);
        a0 += select(wm * v0 + w0 * v1 + wp * v2, ws * b.lo.x, outside);
        a1 += select(wm * v1 + w0 * v2 + wp * v3, ws * b.lo.y, outside);
        a2 += select(wm * v2 + w0 * v3 + wp * v4, ws * b.lo.z, outside);
        a3 += select(wm * v3 + w0 * v4 + wp * v5, ws * b.lo.w, outside);
        a4 += select(wm * v4 + w0 * v5 + wp * v6, ws * b.hi.x, outside);
        a5 += select(wm * v5 + w0 * v6 + wp * v7, ws * b.hi.y, outside);
        a6 += select(wm * v6 + w0 * v7 + wp * v8, ws * b.hi.z, outside);
        a7 += select(wm * v7 + w0 * v8 + wp * v9, ws * b.hi.w, outside);
    }
    if d0 + 0u < g.d { out3[g.base2 + (d0 + 0u) * hw + pix] = a0; }
    if d0 + 1u < g.d { out3[g.base2 + (d0 + 1u) * hw + pix] = a1; }
    if d0 + 2u < g.d { out3[g.base2 + (d0 + 2u) * hw + pix] = a2; }
    if d0 + 3u < g.d { out3[g.base2 + (d0 + 3u) * hw + pix] = a3; }
    if d0 + 4u < g.d { out3[g.base2 + (d0 + 4u) * hw + pix] = a4; }
    if d0 + 5u < g.d { out3[g.base2 + (d0 + 5u) * hw + pix] = a5; }
    if d0 + 6u < g.d { out3[g.base2 + (d0 + 6u) * hw + pix] = a6; }
    if d0 + 7u < g.d { out3[g.base2 + (d0 + 7u) * hw + pix] = a7; }
}

// gx(p) = Σ_k [p − off_k inside] gy(p − off_k)·W_{p − off_k}[k] + Σ_{k: p + off_k outside} gy(p)·W_p[k]:
// the gather form of the scatter in the reference (in1 = gy, in2 = filters). As lga_forward, an
// invocation per (pixel, 8 consecutive disparities): each spatial tap loads its source pixel's
// 3 filter values and 10 planes of gy there (zero past D), which the 8 outputs share; the taps of
// the pixel's own outputs that leave the volume sum to one factor per output.
@compute @workgroup_size(WG)
fn lga_backward_data(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                     @builtin(local_invocation_index) li: u32) {
    let b = block_of(linear(wg, nwg, li));
    if !b.valid { return; }
    let hw = g.h * g.w;
    let pix = b.pix;
    let d0 = b.d0;
    let y = b.y;
    let x = b.x;
    let last = g.d - 1u;
    var a0 = 0.0; var a1 = 0.0; var a2 = 0.0; var a3 = 0.0;
    var a4 = 0.0; var a5 = 0.0; var a6 = 0.0; var a7 = 0.0;
    // Own filters whose tap leaves the plane (all three disparity taps), and those inside the
    // plane that leave D below (d − 1 at d = 0) or above (d + 1 at the last plane).
    var reach_out = 0.0; var low = 0.0; var high = 0.0;
    for (var s = 0u; s < 25u; s++) {
        let oy = i32(s / 5u) - 2;
        let ox = i32(s % 5u) - 2;
        let own_m = in2[g.base1 + s * hw + pix];
        let own_0 = in2[g.base1 + (25u + s) * hw + pix];
        let own_p = in2[g.base1 + (50u + s) * hw + pix];
        let ry = y + oy;
        let rx = x + ox;
        let reached = ry >= 0 && ry < i32(g.h) && rx >= 0 && rx < i32(g.w);
        reach_out += select(own_m + own_0 + own_p, 0.0, reached);
        low += select(0.0, own_m, reached);
        high += select(0.0, own_p, reached);
        // The source pixel whose tap s reads this pixel.
        let sy = y - oy;
        let sx = x - ox;
        let inside = sy >= 0 && sy < i32(g.h) && sx >= 0 && sx < i32(g.w);
        let q = u32(clamp(sy, 0, i32(g.h) - 1)) * g.w + u32(clamp(sx, 0, i32(g.w) - 1));
        let fm = select(0.0, in2[g.base1 + s * hw + q], inside);
        let f0 = select(0.0, in2[g.base1 + (25u + s) * hw + q], inside);
        let fp = select(0.0, in2[g.base1 + (50u + s) * hw + q], inside);
        // u_i: gy at plane d0 − 1 + i of the source pixel, 0 outside the volume.
        let u0 = select(0.0, x_at(max(d0, 1u) - 1u, q), inside && d0 > 0u);
        let u1 = select(0.0, x_at(min(d0 + 0u, last), q), inside && d0 + 0u < g.d);
        let u2 = select(0.0, x_at(min(d0 + 1u, last), q), inside && d0 + 1u < g.d);
        let u3 = select(0.0, x_at(min(d0 + 2u, last), q), inside && d0 + 2u < g.d);
        let u4 = select(0.0, x_at(min(d0 + 3u, last), q), inside && d0 + 3u < g.d);
        let u5 = select(0.0, x_at(min(d0 + 4u, last), q), inside && d0 + 4u < g.d);
        let u6 = select(0.0, x_at(min(d0 + 5u, last), q), inside && d0 + 5u < g.d);
        let u7 = select(0.0, x_at(min(d0 + 6u, last), q), inside && d0 + 6u < g.d);
        let u8 = select(0.0, x_at(min(d0 + 7u, last), q), inside && d0 + 7u < g.d);
        let u9 = select(0.0, x_at(min(d0 + 8u, last), q), inside && d0 + 8u < g.d);
        a0 += fm * u2 + f0 * u1 + fp * u0;
        a1 += fm * u3 + f0 * u2 + fp * u1;
        a2 += fm * u4 + f0 * u3 + fp * u2;
        a3 += fm * u5 + f0 * u4 + fp * u3;
        a4 += fm * u6 + f0 * u5 + fp * u4;
        a5 += fm * u7 + f0 * u6 + fp * u5;
        a6 += fm * u8 + f0 * u7 + fp * u6;
        a7 += fm * u9 + f0 * u8 + fp * u7;
    }
    if d0 + 0u < g.d { out3[g.base2 + (d0 + 0u) * hw + pix] = a0 + b.lo.x * (reach_out + select(0.0, low, d0 + 0u == 0u) + select(0.0, high, d0 + 0u == last)); }
    if d0 + 1u < g.d { out3[g.base2 + (d0 + 1u) * hw + pix] = a1 + b.lo.y * (reach_out + select(0.0, low, d0 + 1u == 0u) + select(0.0, high, d0 + 1u == last)); }
    if d0 + 2u < g.d { out3[g.base2 + (d0 + 2u) * hw + pix] = a2 + b.lo.z * (reach_out + select(0.0, low, d0 + 2u == 0u) + select(0.0, high, d0 + 2u == last)); }
    if d0 + 3u < g.d { out3[g.base2 + (d0 + 3u) * hw + pix] = a3 + b.lo.w * (reach_out + select(0.0, low, d0 + 3u == 0u) + select(0.0, high, d0 + 3u == last)); }
    if d0 + 4u < g.d { out3[g.base2 + (d0 + 4u) * hw + pix] = a4 + b.hi.x * (reach_out + select(0.0, low, d0 + 4u == 0u) + select(0.0, high, d0 + 4u == last)); }
    if d0 + 5u < g.d { out3[g.base2 + (d0 + 5u) * hw + pix] = a5 + b.hi.y * (reach_out + select(0.0, low, d0 + 5u == 0u) + select(0.0, high, d0 + 5u == last)); }
    if d0 + 6u < g.d { out3[g.base2 + (d0 + 6u) * hw + pix] = a6 + b.hi.z * (reach_out + select(0.0, low, d0 + 6u == 0u) + select(0.0, high, d0 + 6u == last)); }
    if d0 + 7u < g.d { out3[g.base2 + (d0 + 7u) * hw + pix] = a7 + b.hi.w * (reach_out + select(0.0, low, d0 + 7u == 0u) + select(0.0, high, d0 + 7u == last)); }
}

// gW[k,y,x] = Σ_d gy(d,y,x)·V(d+dd, y+dy, x+dx) (in1 = x, in2 = gy). An invocation per (spatial
// tap s, pixel) makes the three taps (dd = −1, 0, 1) of s: walking down D, each plane loads gy, the
// centre and one new plane of the tap's column, which the three share.
@compute @workgroup_size(WG)
fn lga_backward_filter(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                       @builtin(local_invocation_index) li: u32) {
    let idx = linear(wg, nwg, li);
    let hw = g.h * g.w;
    if idx >= 25u * hw { return; }
    let s = idx / hw;
    let pix = idx % hw;
    let qy = i32(pix / g.w) + i32(s / 5u) - 2;
    let qx = i32(pix % g.w) + i32(s % 5u) - 2;
    let inside = qy >= 0 && qy < i32(g.h) && qx >= 0 && qx < i32(g.w);
    let q = u32(clamp(qy, 0, i32(g.h) - 1)) * g.w + u32(clamp(qx, 0, i32(g.w) - 1));
    let last = g.d - 1u;
    var sm = 0.0; var s0 = 0.0; var sp = 0.0;
    // The tap's column at planes d − 1, d (in the plane: the centre where the tap is outside).
    var below = 0.0;
    var here = x_at(0u, q);
    for (var d = 0u; d < g.d; d++) {
        let gy = in2[g.base1 + d * hw + pix];
        let centre = x_at(d, pix);
        let above = x_at(min(d + 1u, last), q);
        sm += gy * select(centre, below, inside && d > 0u);
        s0 += gy * select(centre, here, inside);
        sp += gy * select(centre, above, inside && d < last);
        below = here;
        here = above;
    }
    out3[g.base2 + s * hw + pix] = sm;
    out3[g.base2 + (25u + s) * hw + pix] = s0;
    out3[g.base2 + (50u + s) * hw + pix] = sp;
}
