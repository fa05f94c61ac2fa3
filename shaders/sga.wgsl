// Semi-global guided aggregation, one direction per dispatch (see gastereo_ref::sga for the
// semantics). One workgroup per (channel, path); its invocations share the disparities, keep the
// previous pixel's D values in workgroup memory and reduce their max every step; the whole scan
// along the path runs inside the shader. The *_lines entries are the variant without workgroups.

struct Sga {
    c_len: u32,   // channels in this dispatch's windows
    d: u32, h: u32, w: u32,
    dir: u32,     // 0 down, 1 up, 2 right, 3 left
    accumulate: u32,
    base_cost: u32, base_guid: u32, base_agg: u32, base_mask: u32, base_gy: u32, base_gcost: u32, base_gguid: u32,
}

@group(0) @binding(0) var<uniform> s: Sga;
@group(0) @binding(1) var<storage, read> cost: array<f32>;
// The five weights of this direction, (channel, k, H·W).
@group(0) @binding(2) var<storage, read> guid: array<f32>;
// sga_forward: the running max over directions; sga_aggregate: this direction's A.
@group(0) @binding(3) var<storage, read_write> out: array<f32>;
@group(0) @binding(4) var<storage, read_write> mask: array<f32>;
// sga_backward
@group(0) @binding(3) var<storage, read> agg: array<f32>;
@group(0) @binding(4) var<storage, read> mask_in: array<f32>;
@group(0) @binding(5) var<storage, read> gy: array<f32>;
@group(0) @binding(6) var<storage, read_write> gcost: array<f32>;
@group(0) @binding(7) var<storage, read_write> gguid: array<f32>;

const WG: u32 = 64u;
// Disparities per invocation: D ≤ WG·PER.
const PER: u32 = 4u;
const MAX_D: u32 = 256u;

var<workgroup> rows: array<f32, 2 * MAX_D>;
var<workgroup> maxes: array<f32, 2 * WG>;
var<workgroup> red: array<f32, WG>;
var<workgroup> red4: array<vec4<f32>, WG>;
var<workgroup> redv: array<f32, WG>;
var<workgroup> redi: array<u32, WG>;
var<workgroup> tnext: array<f32, MAX_D>;

struct Line {
    c: u32,
    line: u32,
    len: u32,
    valid: bool,
}

fn line_of(wg: vec3<u32>, nwg: vec3<u32>) -> Line {
    let id = wg.x + wg.y * nwg.x;
    let lines = select(s.h, s.w, s.dir < 2u);
    return Line(id / lines, id % lines, select(s.w, s.h, s.dir < 2u), id < s.c_len * lines);
}

// Pixel index (y·W + x) of step t along a path.
fn pixel(line: u32, t: u32) -> u32 {
    switch s.dir {
        case 0u: { return t * s.w + line; }
        case 1u: { return (s.h - 1u - t) * s.w + line; }
        case 2u: { return line * s.w + t; }
        default: { return line * s.w + (s.w - 1u - t); }
    }
}

fn weight(c: u32, k: u32, p: u32) -> f32 {
    return guid[s.base_guid + (c * 5u + k) * s.h * s.w + p];
}

// A(p,d) from the previous pixel's row (at `rows[before..]`) and its max.
fn aggregate(c: u32, p: u32, d: u32, first: bool, prev_max: f32, before: u32) -> f32 {
    let hw = s.h * s.w;
    let cst = cost[s.base_cost + (c * s.d + d) * hw + p];
    let w0 = weight(c, 0u, p);
    let w1 = weight(c, 1u, p);
    let w2 = weight(c, 2u, p);
    let w3 = weight(c, 3u, p);
    let w4 = weight(c, 4u, p);
    if first {
        return cst * (w0 + w1 + w2 + w3 + w4);
    }
    let lower = select(cst, rows[before + max(d, 1u) - 1u], d >= 1u);
    let upper = select(cst, rows[before + min(d + 1u, s.d - 1u)], d + 1u < s.d);
    return w0 * cst + w1 * rows[before + d] + w2 * lower + w3 * upper + w4 * prev_max;
}

// Writes A at element `at`: this direction's A (`store`), or into the running max over
// directions with its winner, strictly greater only, so that ties keep the earlier direction.
fn put(at: u32, a: f32, store: bool) {
    if store {
        out[s.base_agg + at] = a;
    } else if s.dir == 0u || out[s.base_agg + at] < a {
        out[s.base_agg + at] = a;
        mask[s.base_mask + at] = f32(s.dir);
    }
}

// Max over the workgroup in half `now` of `maxes`; the other half may still be read.
fn reduce_max(li: u32, v: f32, now: u32) -> f32 {
    let r = now * WG;
    maxes[r + li] = v;
    workgroupBarrier();
    for (var stride = WG / 2u; stride > 0u; stride = stride / 2u) {
        if li < stride { maxes[r + li] = max(maxes[r + li], maxes[r + li + stride]); }
        workgroupBarrier();
    }
    return maxes[r];
}

// Scans one path; `store` writes this direction's A instead of folding it into the max.
// The previous pixel's row and the reduction are double-buffered by step parity, so a step needs
// no barrier before it writes: only those of the tree reduction of its max.
fn scan(wg: vec3<u32>, nwg: vec3<u32>, li: u32, store: bool) {
    let l = line_of(wg, nwg);
    if !l.valid { return; }
    let hw = s.h * s.w;
    var prev_max = 0.0;
    for (var t = 0u; t < l.len; t++) {
        let p = pixel(l.line, t);
        let now = t % 2u;
        let before = (1u - now) * MAX_D;
        var m = -3.4e38;
        for (var j = 0u; j < PER; j++) {
            let d = li + j * WG;
            if d >= s.d { continue; }
            let a = aggregate(l.c, p, d, t == 0u, prev_max, before);
            rows[now * MAX_D + d] = a;
            m = max(m, a);
            let at = (l.c * s.d + d) * hw + p;
            put(at, a, store);
        }
        prev_max = reduce_max(li, m, now);
    }
}

@compute @workgroup_size(WG)
fn sga_forward(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
               @builtin(local_invocation_index) li: u32) {
    scan(wg, nwg, li, false);
}

// The variant without workgroups: one invocation per (channel, path), the path's D values in its
// own private array; no workgroup memory and no barriers, for adapters that run invocations on CPU
// cores (lavapipe), where the per-step reductions' barriers cost more than the step. The same
// arithmetic as `scan` and `sga_backward`, the sums over D taken in order.
struct Path {
    c: u32,
    line: u32,
    len: u32,
    valid: bool,
}

fn path_of(wg: vec3<u32>, nwg: vec3<u32>, li: u32) -> Path {
    let id = (wg.x + wg.y * nwg.x) * WG + li;
    let lines = select(s.h, s.w, s.dir < 2u);
    return Path(id / lines, id % lines, select(s.w, s.h, s.dir < 2u), id < s.c_len * lines);
}

// Step t of a path, at pixel p: A(p, ·) into `row` (which holds A of the previous pixel), and
// its max returned.
fn path_step(c: u32, p: u32, t: u32, row: ptr<function, array<f32, MAX_D>>, prev_max: f32) -> f32 {
    let hw = s.h * s.w;
    let w0 = weight(c, 0u, p);
    let w1 = weight(c, 1u, p);
    let w2 = weight(c, 2u, p);
    let w3 = weight(c, 3u, p);
    let w4 = weight(c, 4u, p);
    var m = -3.4e38;
    // The previous pixel's A at d − 1, before this step overwrites it.
    var below = 0.0;
    for (var d = 0u; d < s.d; d++) {
        let cst = cost[s.base_cost + (c * s.d + d) * hw + p];
        var a: f32;
        if t == 0u {
            a = cst * (w0 + w1 + w2 + w3 + w4);
        } else {
            let here = (*row)[d];
            let lower = select(cst, below, d >= 1u);
            let upper = select(cst, (*row)[min(d + 1u, s.d - 1u)], d + 1u < s.d);
            a = w0 * cst + w1 * here + w2 * lower + w3 * upper + w4 * prev_max;
            below = here;
        }
        (*row)[d] = a;
        m = max(m, a);
    }
    return m;
}

fn scan_path(l: Path, store: bool) {
    if !l.valid { return; }
    var row: array<f32, MAX_D>;
    var prev_max = 0.0;
    for (var t = 0u; t < l.len; t++) {
        let p = pixel(l.line, t);
        prev_max = path_step(l.c, p, t, &row, prev_max);
        for (var d = 0u; d < s.d; d++) {
            put((l.c * s.d + d) * s.h * s.w + p, row[d], store);
        }
    }
}

// sga_max_lines: inference, where no backward needs the winning directions: each direction folds
// into the running max in `out` with an unconditional store and writes no mask (lavapipe,
// `--quick`: 18 → 14.5 ms, and one volume less memory).
fn scan_path_max(l: Path) {
    if !l.valid { return; }
    var row: array<f32, MAX_D>;
    var prev_max = 0.0;
    for (var t = 0u; t < l.len; t++) {
        let p = pixel(l.line, t);
        prev_max = path_step(l.c, p, t, &row, prev_max);
        for (var d = 0u; d < s.d; d++) {
            let at = (l.c * s.d + d) * s.h * s.w + p;
            let a = row[d];
            let o = s.base_agg + at;
            out[o] = select(a, max(out[o], a), s.dir != 0u);
        }
    }
}

@compute @workgroup_size(WG)
fn sga_max_lines(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                 @builtin(local_invocation_index) li: u32) {
    scan_path_max(path_of(wg, nwg, li));
}

@compute @workgroup_size(WG)
fn sga_forward_lines(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                     @builtin(local_invocation_index) li: u32) {
    scan_path(path_of(wg, nwg, li), false);
}

@compute @workgroup_size(WG)
fn sga_aggregate_lines(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                       @builtin(local_invocation_index) li: u32) {
    scan_path(path_of(wg, nwg, li), true);
}

@compute @workgroup_size(WG)
fn sga_aggregate(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                 @builtin(local_invocation_index) li: u32) {
    scan(wg, nwg, li, true);
}

// Sums of four values and of a fifth, and the first argmax of a sixth, over the workgroup.
// Callers must have passed a barrier since they last read the previous result.
struct Reduced {
    sums: vec4<f32>,
    sum5: f32,
    best: f32,
    best_at: u32,
}

fn reduce_all(li: u32, sums: vec4<f32>, sum5: f32, best: f32, best_at: u32) -> Reduced {
    red4[li] = sums;
    red[li] = sum5;
    redv[li] = best;
    redi[li] = best_at;
    workgroupBarrier();
    for (var stride = WG / 2u; stride > 0u; stride = stride / 2u) {
        if li < stride {
            red4[li] += red4[li + stride];
            red[li] += red[li + stride];
            let v = redv[li + stride];
            let i = redi[li + stride];
            if v > redv[li] || (v == redv[li] && i < redi[li]) {
                redv[li] = v;
                redi[li] = i;
            }
        }
        workgroupBarrier();
    }
    return Reduced(red4[0], red[0], redv[0], redi[0]);
}

// The exact gradient of one direction (see gastereo_ref::sga::sga_backward), walking each path
// backwards. T(s,·) of the successor lives in `tnext`; the output gradient reaches this direction
// only where it won (`mask_in`).
@compute @workgroup_size(WG)
fn sga_backward(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                @builtin(local_invocation_index) li: u32) {
    let l = line_of(wg, nwg);
    if !l.valid { return; }
    let hw = s.h * s.w;
    let c = l.c;
    // k* of the last pixel, the first one visited.
    var kstar_p = 0u;
    {
        let p = pixel(l.line, l.len - 1u);
        var bv = -3.4e38;
        var bi = 0u;
        for (var j = 0u; j < PER; j++) {
            let d = li + j * WG;
            if d < s.d {
                let a = agg[s.base_agg + (c * s.d + d) * hw + p];
                if a > bv { bv = a; bi = d; }
            }
        }
        kstar_p = reduce_all(li, vec4<f32>(0.0), 0.0, bv, bi).best_at;
    }
    // w4(s) · Σ_d T(s,d) of the successor: what its max term sends back to A(p, k*(p)).
    var to_max = 0.0;
    for (var step = 0u; step < l.len; step++) {
        let t = l.len - 1u - step;
        let p = pixel(l.line, t);
        let first = t == 0u;
        let has_succ = step > 0u;
        var w_succ = vec3<f32>(0.0);
        if has_succ {
            let sp = pixel(l.line, t + 1u);
            w_succ = vec3<f32>(weight(c, 1u, sp), weight(c, 2u, sp), weight(c, 3u, sp));
        }
        var q = 0u;
        if !first { q = pixel(l.line, t - 1u); }
        let w0 = weight(c, 0u, p);
        let w1 = weight(c, 1u, p);
        let w2 = weight(c, 2u, p);
        let w3 = weight(c, 3u, p);
        let w4 = weight(c, 4u, p);
        var tv: array<f32, PER>;
        var sums = vec4<f32>(0.0);
        var sum5 = 0.0;
        var bv = -3.4e38;
        var bi = 0u;
        for (var j = 0u; j < PER; j++) {
            let d = li + j * WG;
            if d >= s.d { continue; }
            let at = (c * s.d + d) * hw + p;
            var tval = select(0.0, gy[s.base_gy + at], u32(mask_in[s.base_mask + at]) == s.dir);
            if has_succ {
                tval += w_succ.x * tnext[d];
                if d + 1u < s.d { tval += w_succ.y * tnext[d + 1u]; }
                if d >= 1u { tval += w_succ.z * tnext[d - 1u]; }
                if d == kstar_p { tval += to_max; }
            }
            tv[j] = tval;
            let cst = cost[s.base_cost + at];
            var dc = w0 + w1 + w2 + w3 + w4;
            if !first {
                dc = w0 + select(0.0, w2, d == 0u) + select(0.0, w3, d + 1u == s.d);
                let row = s.base_agg + c * s.d * hw + q;
                let aq = agg[row + d * hw];
                let lower = select(cst, agg[row + (max(d, 1u) - 1u) * hw], d >= 1u);
                let upper = select(cst, agg[row + min(d + 1u, s.d - 1u) * hw], d + 1u < s.d);
                sums.z += tval * aq;
                sums.w += tval * lower;
                sum5 += tval * upper;
                if aq > bv { bv = aq; bi = d; }
            }
            sums.x += tval;
            sums.y += tval * cst;
            let gi = s.base_gcost + at;
            gcost[gi] = tval * dc + select(0.0, gcost[gi], s.accumulate != 0u);
        }
        workgroupBarrier();
        for (var j = 0u; j < PER; j++) {
            let d = li + j * WG;
            if d < s.d { tnext[d] = tv[j]; }
        }
        let r = reduce_all(li, sums, sum5, bv, bi);
        if li == 0u {
            let g = s.base_gguid + c * 5u * hw + p;
            if first {
                // A = C·Σw at the first pixel: every weight's gradient is Σ_d T·C.
                for (var k = 0u; k < 5u; k++) { gguid[g + k * hw] = r.sums.y; }
            } else {
                gguid[g] = r.sums.y;
                gguid[g + hw] = r.sums.z;
                gguid[g + 2u * hw] = r.sums.w;
                gguid[g + 3u * hw] = r.sum5;
                gguid[g + 4u * hw] = r.best * r.sums.x;
            }
        }
        to_max = w4 * r.sums.x;
        kstar_p = r.best_at;
    }
}

// sga_backward with one invocation per path (see scan_path).
@compute @workgroup_size(WG)
fn sga_backward_lines(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                      @builtin(local_invocation_index) li: u32) {
    let l = path_of(wg, nwg, li);
    if !l.valid { return; }
    let hw = s.h * s.w;
    let c = l.c;
    // T of the successor, overwritten in place by this pixel's.
    var tnext: array<f32, MAX_D>;
    // k* of the last pixel, the first one visited.
    var kstar_p = 0u;
    {
        let p = pixel(l.line, l.len - 1u);
        var bv = -3.4e38;
        for (var d = 0u; d < s.d; d++) {
            let a = agg[s.base_agg + (c * s.d + d) * hw + p];
            if a > bv { bv = a; kstar_p = d; }
        }
    }
    var to_max = 0.0;
    for (var step = 0u; step < l.len; step++) {
        let t = l.len - 1u - step;
        let p = pixel(l.line, t);
        let first = t == 0u;
        let has_succ = step > 0u;
        var w_succ = vec3<f32>(0.0);
        if has_succ {
            let sp = pixel(l.line, t + 1u);
            w_succ = vec3<f32>(weight(c, 1u, sp), weight(c, 2u, sp), weight(c, 3u, sp));
        }
        var q = 0u;
        if !first { q = pixel(l.line, t - 1u); }
        let w0 = weight(c, 0u, p);
        let w1 = weight(c, 1u, p);
        let w2 = weight(c, 2u, p);
        let w3 = weight(c, 3u, p);
        let w4 = weight(c, 4u, p);
        var sums = vec4<f32>(0.0);
        var sum5 = 0.0;
        var bv = -3.4e38;
        var bi = 0u;
        // The successor's T at d − 1, before this pixel's overwrote it.
        var below = 0.0;
        for (var d = 0u; d < s.d; d++) {
            let at = (c * s.d + d) * hw + p;
            var tval = select(0.0, gy[s.base_gy + at], u32(mask_in[s.base_mask + at]) == s.dir);
            let here = tnext[d];
            if has_succ {
                tval += w_succ.x * here;
                if d + 1u < s.d { tval += w_succ.y * tnext[d + 1u]; }
                if d >= 1u { tval += w_succ.z * below; }
                if d == kstar_p { tval += to_max; }
            }
            below = here;
            tnext[d] = tval;
            let cst = cost[s.base_cost + at];
            var dc = w0 + w1 + w2 + w3 + w4;
            if !first {
                dc = w0 + select(0.0, w2, d == 0u) + select(0.0, w3, d + 1u == s.d);
                let row = s.base_agg + c * s.d * hw + q;
                let aq = agg[row + d * hw];
                let lower = select(cst, agg[row + (max(d, 1u) - 1u) * hw], d >= 1u);
                let upper = select(cst, agg[row + min(d + 1u, s.d - 1u) * hw], d + 1u < s.d);
                sums.z += tval * aq;
                sums.w += tval * lower;
                sum5 += tval * upper;
                if aq > bv { bv = aq; bi = d; }
            }
            sums.x += tval;
            sums.y += tval * cst;
            let gi = s.base_gcost + at;
            gcost[gi] = tval * dc + select(0.0, gcost[gi], s.accumulate != 0u);
        }
        let g = s.base_gguid + c * 5u * hw + p;
        if first {
            for (var k = 0u; k < 5u; k++) { gguid[g + k * hw] = sums.y; }
        } else {
            gguid[g] = sums.y;
            gguid[g + hw] = sums.z;
            gguid[g + 2u * hw] = sums.w;
            gguid[g + 3u * hw] = sum5;
            gguid[g + 4u * hw] = bv * sums.x;
        }
        to_max = w4 * sums.x;
        kstar_p = bi;
    }
}
