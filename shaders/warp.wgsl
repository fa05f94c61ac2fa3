// Warping along x by a disparity (see gastereo_ref::warp): row (n, c, h) of x sampled at
// s = w − d(n, h, w), linearly between columns floor(s) and floor(s) + 1, each 0 outside the row;
// a non-finite s reads 0. One dispatch covers `c_len` channels of `rows` rows each of one sample
// (whole channels, or one channel's range of rows where a channel exceeds a binding): element
// (ch, r, col) of x, y and their gradients sits at (ch·rows + r)·w + col of its window, and its
// disparity at r·w + col of the disparity's.

struct Warp {
    c_len: u32,
    rows: u32,
    w: u32,
    // Add the disparity gradient of these channels to what the window holds (later channel chunks).
    accumulate: u32,
    base_a: u32, base_b: u32, base_c: u32, base_out: u32,
}

@group(0) @binding(0) var<uniform> k: Warp;
// warp_forward: x, disp → y
@group(0) @binding(1) var<storage, read> x: array<f32>;
@group(0) @binding(2) var<storage, read> disp: array<f32>;
@group(0) @binding(3) var<storage, read_write> y: array<f32>;
// warp_backward_input: gy, disp → gx
@group(0) @binding(1) var<storage, read> gy_in: array<f32>;
@group(0) @binding(3) var<storage, read_write> gx: array<f32>;
// warp_backward_disparity: x, disp, gy → gd
@group(0) @binding(3) var<storage, read> gy: array<f32>;
@group(0) @binding(4) var<storage, read_write> gd: array<f32>;

const WG: u32 = 64u;

fn linear(wg: vec3<u32>, nwg: vec3<u32>, li: u32) -> u32 {
    return (wg.x + wg.y * nwg.x) * WG + li;
}

// The left tap's column (−1 … w − 1) and the right tap's weight of position s; `ok` is false
// where neither tap lies in the row (and for NaN, which fails every comparison).
struct Taps {
    i: i32,
    lambda: f32,
    ok: bool,
}

fn taps(s: f32) -> Taps {
    if !(s > -1.0 && s < f32(k.w)) {
        return Taps(0, 0.0, false);
    }
    let f = floor(s);
    return Taps(i32(f), s - f, true);
}

fn in_row(i: i32) -> bool {
    return i >= 0 && i < i32(k.w);
}

// x's value at column i of the row starting at `row` (0 outside).
fn x_at(row: u32, i: i32) -> f32 {
    if !in_row(i) { return 0.0; }
    return x[row + u32(i)];
}

@compute @workgroup_size(WG)
fn warp_forward(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                @builtin(local_invocation_index) li: u32) {
    let idx = linear(wg, nwg, li);
    if idx >= k.c_len * k.rows * k.w { return; }
    let col = idx % k.w;
    let pixel = idx % (k.rows * k.w);
    let t = taps(f32(col) - disp[k.base_b + pixel]);
    var v = 0.0;
    if t.ok {
        let row = k.base_a + idx - col;
        v = (1.0 - t.lambda) * x_at(row, t.i) + t.lambda * x_at(row, t.i + 1);
    }
    y[k.base_out + idx] = v;
}

// One invocation a row: it owns the row of gx and scatters the row's output gradients into it.
@compute @workgroup_size(WG)
fn warp_backward_input(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                       @builtin(local_invocation_index) li: u32) {
    let row = linear(wg, nwg, li);
    if row >= k.c_len * k.rows { return; }
    let start = row * k.w;
    let drow = (row % k.rows) * k.w;
    for (var col = 0u; col < k.w; col++) {
        gx[k.base_out + start + col] = 0.0;
    }
    for (var col = 0u; col < k.w; col++) {
        let g = gy_in[k.base_a + start + col];
        let t = taps(f32(col) - disp[k.base_b + drow + col]);
        if !t.ok { continue; }
        if in_row(t.i) {
            gx[k.base_out + start + u32(t.i)] += (1.0 - t.lambda) * g;
        }
        if in_row(t.i + 1) {
            gx[k.base_out + start + u32(t.i + 1)] += t.lambda * g;
        }
    }
}

// One invocation a pixel: −Σ over this dispatch's channels of gy·(x[i + 1] − x[i]).
@compute @workgroup_size(WG)
fn warp_backward_disparity(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                           @builtin(local_invocation_index) li: u32) {
    let pixel = linear(wg, nwg, li);
    let plane = k.rows * k.w;
    if pixel >= plane { return; }
    let col = pixel % k.w;
    let t = taps(f32(col) - disp[k.base_b + pixel]);
    var sum = 0.0;
    if t.ok {
        for (var ch = 0u; ch < k.c_len; ch++) {
            let row = k.base_a + ch * plane + pixel - col;
            sum -= gy[k.base_c + ch * plane + pixel] * (x_at(row, t.i + 1) - x_at(row, t.i));
        }
    }
    gd[k.base_out + pixel] = select(0.0, gd[k.base_out + pixel], k.accumulate == 1u) + sum;
}
