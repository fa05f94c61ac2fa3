// ReLU, its backward, multiplication by a constant and elementwise addition over one flat window of
// each tensor. Every window is an element range; `base*` are the element offsets of the range in
// its binding.

struct Params {
    len: u32,
    base0: u32,
    base1: u32,
    base2: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> in0: array<f32>;
@group(0) @binding(2) var<storage, read_write> out1: array<f32>;
@group(0) @binding(2) var<storage, read> in1: array<f32>;
@group(0) @binding(3) var<storage, read_write> out2: array<f32>;

const WG: u32 = 256u;

fn flat(wg: vec3<u32>, n: vec3<u32>, li: u32) -> u32 {
    return (wg.x + wg.y * n.x) * WG + li;
}

@compute @workgroup_size(WG)
fn relu(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) n: vec3<u32>,
        @builtin(local_invocation_index) li: u32) {
    let i = flat(wg, n, li);
    if i >= p.len { return; }
    out1[p.base1 + i] = max(in0[p.base0 + i], 0.0);
}

// The gradient passes where the input is positive (PyTorch's rule).
@compute @workgroup_size(WG)
fn relu_backward(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) n: vec3<u32>,
                 @builtin(local_invocation_index) li: u32) {
    let i = flat(wg, n, li);
    if i >= p.len { return; }
    out2[p.base2 + i] = select(0.0, in1[p.base1 + i], in0[p.base0 + i] > 0.0);
}

// `scale` has two tensors, so its third parameter slot holds the factor's f32 bits.
@compute @workgroup_size(WG)
fn scale(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) n: vec3<u32>,
         @builtin(local_invocation_index) li: u32) {
    let i = flat(wg, n, li);
    if i >= p.len { return; }
    out1[p.base1 + i] = in0[p.base0 + i] * bitcast<f32>(p.base2);
}

@compute @workgroup_size(WG)
fn add(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) n: vec3<u32>,
       @builtin(local_invocation_index) li: u32) {
    let i = flat(wg, n, li);
    if i >= p.len { return; }
    out2[p.base2 + i] = in0[p.base0 + i] + in1[p.base1 + i];
}

// A plain copy, four floats at a time: the bandwidth ceiling of `gastereo bench` (len and the bases
// in vec4s).
@group(0) @binding(1) var<storage, read> src4: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read_write> dst4: array<vec4<f32>>;

@compute @workgroup_size(WG)
fn copy(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) n: vec3<u32>,
        @builtin(local_invocation_index) li: u32) {
    let i = flat(wg, n, li);
    if i >= p.len { return; }
    dst4[p.base1 + i] = src4[p.base0 + i];
}
