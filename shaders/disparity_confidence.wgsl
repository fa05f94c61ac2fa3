// DisparityConfidence: the probability mass on the planes within `radius` of each disparity's
// nearest plane (clamped to the planes there are), over the middle axis of an (outer, D, inner)
// window, with the disparities and the result in (outer, inner) windows. One invocation per
// (outer, inner) position.

struct Axis {
    outer: u32, len: u32, inner: u32,
    base0: u32, base1: u32, base2: u32,
    radius: u32,
}

@group(0) @binding(0) var<uniform> a: Axis;
@group(0) @binding(1) var<storage, read> prob: array<f32>;
@group(0) @binding(2) var<storage, read> disp: array<f32>;
@group(0) @binding(3) var<storage, read_write> conf: array<f32>;

const WG: u32 = 64u;

@compute @workgroup_size(WG)
fn disparity_confidence(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                        @builtin(local_invocation_index) li: u32) {
    let idx = (wg.x + wg.y * nwg.x) * WG + li;
    if idx >= a.outer * a.inner { return; }
    let at = a.base0 + (idx / a.inner) * a.len * a.inner + idx % a.inner;
    let centre = u32(clamp(floor(disp[a.base1 + idx] + 0.5), 0.0, f32(a.len - 1u)));
    var mass = 0.0;
    for (var d = select(0u, centre - a.radius, centre > a.radius); d < min(centre + a.radius + 1u, a.len); d++) {
        mass += prob[at + d * a.inner];
    }
    conf[a.base2 + idx] = mass;
}
