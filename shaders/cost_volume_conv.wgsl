// The 3×3×3 convolution (stride 1, padding 1) of the volume by kernel columns (see
// gastereo_cpu::cost_volume_conv): column_weights reorders one half of the weight (O, 2C, 3, 3, 3)
// into a 2D weight (O·9, C, 3, 1) whose channel o·9 + kd·3 + kw is column (kd, kw) of output o;
// after the 2D convolutions of each view by it, column_sum adds for each output the 18 masked,
// shifted rows: plane d' = d + kd − 1 at column x' = x + kw − 1, where d' ≤ x' < W. (column_weights
// reads the weight at base_l and writes at base_out.)

const WG: u32 = 64u;

fn linear(wg: vec3<u32>, nwg: vec3<u32>, li: u32) -> u32 {
    return (wg.x + wg.y * nwg.x) * WG + li;
}

struct Columns {
    o_len: u32, c: u32, half: u32,
    planes: u32, h: u32, w: u32,
    base_out: u32, base_l: u32, base_r: u32,
}

@group(0) @binding(0) var<uniform> kc: Columns;
@group(0) @binding(1) var<storage, read> weight: array<f32>;
@group(0) @binding(2) var<storage, read_write> columns: array<f32>;
@group(0) @binding(1) var<storage, read> col_l: array<f32>;
@group(0) @binding(2) var<storage, read> col_r: array<f32>;
@group(0) @binding(3) var<storage, read_write> conv_out: array<f32>;

@compute @workgroup_size(WG)
fn column_weights(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                  @builtin(local_invocation_index) li: u32) {
    let idx = linear(wg, nwg, li);
    if idx >= kc.o_len * 9u * kc.c * 3u { return; }
    let kh = idx % 3u;
    let ci = (idx / 3u) % kc.c;
    let col = (idx / (3u * kc.c)) % 9u;
    let o = idx / (27u * kc.c);
    let kd = col / 3u;
    let kw = col % 3u;
    columns[kc.base_out + idx] = weight[kc.base_l + (((o * 2u * kc.c + kc.half * kc.c + ci) * 3u + kd) * 3u + kh) * 3u + kw];
}

@compute @workgroup_size(WG)
fn column_sum(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
              @builtin(local_invocation_index) li: u32) {
    let idx = linear(wg, nwg, li);
    if idx >= kc.o_len * kc.planes * kc.h * kc.w { return; }
    let x = i32(idx % kc.w);
    let y = (idx / kc.w) % kc.h;
    let d = i32((idx / (kc.w * kc.h)) % kc.planes);
    let o = idx / (kc.w * kc.h * kc.planes);
    var v = 0.0;
    for (var kd = 0; kd < 3; kd++) {
        let dp = d + kd - 1;
        if dp < 0 || dp >= i32(kc.planes) { continue; }
        for (var kw = 0; kw < 3; kw++) {
            let xp = x + kw - 1;
            if xp < dp || xp >= i32(kc.w) { continue; }
            let row = ((o * 9u + u32(kd * 3 + kw)) * kc.h + y) * kc.w;
            v += col_l[kc.base_l + row + u32(xp)] + col_r[kc.base_r + row + u32(xp - dp)];
        }
    }
    conv_out[kc.base_out + idx] = v;
}
