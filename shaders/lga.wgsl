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
const TAPS: u32 = 75u;

struct Pos {
    d: i32,
    y: i32,
    x: i32,
    valid: bool,
}

fn pos_of(idx: u32) -> Pos {
    let x = idx % g.w;
    let y = (idx / g.w) % g.h;
    let d = idx / (g.w * g.h);
    return Pos(i32(d), i32(y), i32(x), d < g.d);
}

fn offset(k: u32) -> vec3<i32> {
    return vec3<i32>(i32(k / 25u) - 1, i32((k / 5u) % 5u) - 2, i32(k % 5u) - 2);
}

fn inside(d: i32, y: i32, x: i32) -> bool {
    return d >= 0 && d < i32(g.d) && y >= 0 && y < i32(g.h) && x >= 0 && x < i32(g.w);
}

fn at(d: i32, y: i32, x: i32) -> u32 {
    return (u32(d) * g.h + u32(y)) * g.w + u32(x);
}

fn filter_at(k: u32, y: i32, x: i32) -> u32 {
    return (k * g.h + u32(y)) * g.w + u32(x);
}

fn linear(wg: vec3<u32>, nwg: vec3<u32>, li: u32) -> u32 {
    return (wg.x + wg.y * nwg.x) * WG + li;
}

// The value tap k of position p reads: x at p + offset, or the centre outside the volume.
fn tap(p: Pos, k: u32, centre: f32) -> f32 {
    let q = vec3<i32>(p.d, p.y, p.x) + offset(k);
    if inside(q.x, q.y, q.z) { return in1[g.base0 + at(q.x, q.y, q.z)]; }
    return centre;
}

@compute @workgroup_size(WG)
fn lga_forward(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
               @builtin(local_invocation_index) li: u32) {
    let idx = linear(wg, nwg, li);
    let p = pos_of(idx);
    if !p.valid { return; }
    let centre = in1[g.base0 + idx];
    var sum = 0.0;
    for (var k = 0u; k < TAPS; k++) {
        sum += in2[g.base1 + filter_at(k, p.y, p.x)] * tap(p, k, centre);
    }
    out3[g.base2 + idx] = sum;
}

// gx(p) = Σ_k [p − off_k inside] gy(p − off_k)·W_{p − off_k}[k] + Σ_{k: p + off_k outside} gy(p)·W_p[k]:
// the gather form of the scatter in the reference (in1 = gy, in2 = filters).
@compute @workgroup_size(WG)
fn lga_backward_data(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                     @builtin(local_invocation_index) li: u32) {
    let idx = linear(wg, nwg, li);
    let p = pos_of(idx);
    if !p.valid { return; }
    let here = vec3<i32>(p.d, p.y, p.x);
    var sum = 0.0;
    for (var k = 0u; k < TAPS; k++) {
        let o = offset(k);
        let source = here - o;
        if inside(source.x, source.y, source.z) {
            sum += in1[g.base0 + at(source.x, source.y, source.z)] * in2[g.base1 + filter_at(k, source.y, source.z)];
        }
        let reached = here + o;
        if !inside(reached.x, reached.y, reached.z) {
            sum += in1[g.base0 + idx] * in2[g.base1 + filter_at(k, p.y, p.x)];
        }
    }
    out3[g.base2 + idx] = sum;
}

// gW[k,y,x] = Σ_d gy(d,y,x)·V(d+dd, y+dy, x+dx) (in1 = x, in2 = gy); one invocation per (k, y, x).
@compute @workgroup_size(WG)
fn lga_backward_filter(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                       @builtin(local_invocation_index) li: u32) {
    let idx = linear(wg, nwg, li);
    let hw = g.h * g.w;
    if idx >= TAPS * hw { return; }
    let k = idx / hw;
    let pix = idx % hw;
    var sum = 0.0;
    for (var d = 0u; d < g.d; d++) {
        let e = d * hw + pix;
        let p = pos_of(e);
        sum += in2[g.base1 + e] * tap(p, k, in1[g.base0 + e]);
    }
    out3[g.base2 + idx] = sum;
}
