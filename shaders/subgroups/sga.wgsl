// SGA's forward and aggregate scans with subgroup operations, appended to `sga.wgsl` as a module
// of its own for adapters that have them (see `SgaVariant::Subgroup`).
//
// One subgroup per (channel, path); lane l holds disparities l·k … l·k + k − 1 (k = ⌈D / size⌉)
// in private memory. A step takes its max over D with subgroupMax and the two neighbours across
// its block's edges (d − 1 of the first, d + 1 of the last) from the lanes beside it with shuffles:
// no workgroup memory and no barrier. The arithmetic of `aggregate`, term for term.

// Disparities per lane at most: D ≤ SG_PER · subgroup size.
const SG_PER: u32 = 32u;

fn scan_subgroup(wg: vec3<u32>, nwg: vec3<u32>, li: u32, lane: u32, size: u32, store: bool) {
    let id = (wg.x + wg.y * nwg.x) * (WG / size) + li / size;
    let lines = select(s.h, s.w, s.dir < 2u);
    // The same for every lane of a subgroup.
    if id >= s.c_len * lines { return; }
    let c = id / lines;
    let line = id % lines;
    let len = select(s.w, s.h, s.dir < 2u);
    let hw = s.h * s.w;
    let k = (s.d + size - 1u) / size;
    let d0 = lane * k;
    var row: array<f32, SG_PER>;
    var prev_max = 0.0;
    for (var t = 0u; t < len; t++) {
        let p = pixel(line, t);
        let w0 = weight(c, 0u, p);
        let w1 = weight(c, 1u, p);
        let w2 = weight(c, 2u, p);
        let w3 = weight(c, 3u, p);
        let w4 = weight(c, 4u, p);
        // The previous pixel's A at d0 − 1 and d0 + k, from the lanes below and above.
        var below = subgroupShuffleUp(row[k - 1u], 1u);
        let above = subgroupShuffleDown(row[0], 1u);
        var m = -3.4e38;
        for (var j = 0u; j < k; j++) {
            let d = d0 + j;
            if d >= s.d { break; }
            let at = (c * s.d + d) * hw + p;
            let cst = cost[s.base_cost + at];
            var a: f32;
            if t == 0u {
                a = cst * (w0 + w1 + w2 + w3 + w4);
            } else {
                let here = row[j];
                let lower = select(cst, below, d >= 1u);
                let next = select(row[min(j + 1u, SG_PER - 1u)], above, j + 1u == k);
                let upper = select(cst, next, d + 1u < s.d);
                a = w0 * cst + w1 * here + w2 * lower + w3 * upper + w4 * prev_max;
                below = here;
            }
            row[j] = a;
            m = max(m, a);
            put(at, a, store);
        }
        prev_max = subgroupMax(m);
    }
}

@compute @workgroup_size(WG)
fn sga_forward_subgroup(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                        @builtin(local_invocation_index) li: u32,
                        @builtin(subgroup_invocation_id) lane: u32, @builtin(subgroup_size) size: u32) {
    scan_subgroup(wg, nwg, li, lane, size, false);
}

@compute @workgroup_size(WG)
fn sga_aggregate_subgroup(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                          @builtin(local_invocation_index) li: u32,
                          @builtin(subgroup_invocation_id) lane: u32, @builtin(subgroup_size) size: u32) {
    scan_subgroup(wg, nwg, li, lane, size, true);
}
