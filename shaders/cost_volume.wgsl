// The concatenation cost volume (see gastereo_ref::cost_volume), for one half of its channels
// (left features: half 0, right features shifted by the disparity: half 1) and a chunk of them.

struct Cost {
    c_len: u32,
    half: u32,
    planes: u32, h: u32, w: u32,
    base_feat: u32, base_cost: u32,
}

@group(0) @binding(0) var<uniform> k: Cost;
@group(0) @binding(1) var<storage, read> feat: array<f32>;
@group(0) @binding(2) var<storage, read_write> cost: array<f32>;
@group(0) @binding(1) var<storage, read> gcost: array<f32>;
@group(0) @binding(2) var<storage, read_write> gfeat: array<f32>;

const WG: u32 = 64u;

fn linear(wg: vec3<u32>, nwg: vec3<u32>, li: u32) -> u32 {
    return (wg.x + wg.y * nwg.x) * WG + li;
}

@compute @workgroup_size(WG)
fn cost_volume_forward(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                       @builtin(local_invocation_index) li: u32) {
    let idx = linear(wg, nwg, li);
    if idx >= k.c_len * k.planes * k.h * k.w { return; }
    let x = idx % k.w;
    let y = (idx / k.w) % k.h;
    let i = (idx / (k.w * k.h)) % k.planes;
    let c = idx / (k.w * k.h * k.planes);
    var v = 0.0;
    if x >= i {
        v = feat[k.base_feat + (c * k.h + y) * k.w + x - i * k.half];
    }
    cost[k.base_cost + idx] = v;
}

// Left: Σ_{i ≤ x} g[c,i,y,x]; right: Σ_{x + i < W} g[c,i,y,x+i].
@compute @workgroup_size(WG)
fn cost_volume_backward(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                        @builtin(local_invocation_index) li: u32) {
    let idx = linear(wg, nwg, li);
    if idx >= k.c_len * k.h * k.w { return; }
    let x = idx % k.w;
    let y = (idx / k.w) % k.h;
    let c = idx / (k.w * k.h);
    let reach = select(x, k.w - 1u - x, k.half == 1u);
    var sum = 0.0;
    for (var i = 0u; i <= min(reach, k.planes - 1u); i++) {
        sum += gcost[k.base_cost + ((c * k.planes + i) * k.h + y) * k.w + x + i * k.half];
    }
    gfeat[k.base_feat + idx] = sum;
}
