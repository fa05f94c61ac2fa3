// Trilinear resizing with align_corners=False to an explicit size, and its backward in gather
// form. Bilinear runs as (H, 1, W). One dispatch covers a chunk of (sample, channel) slabs, or a
// range of planes (first axis) of one slab too big for a binding: `dst_p0` is the first plane
// written, `src_q0` the first plane bound of the source, `planes` the planes written per slab.
//
// Per axis: scale = in/out (f32), src = max(0, (dst + 0.5)·scale − 0.5), i0 = floor(src),
// i1 = min(i0 + 1, in − 1), λ = src − i0 (0 where i1 = i0: exact copies of the last position).

struct Resize {
    slabs: u32,
    in_d: u32, in_h: u32, in_w: u32,
    out_d: u32, out_h: u32, out_w: u32,
    base0: u32, base1: u32,
    dst_p0: u32, src_q0: u32, src_planes: u32, planes: u32,
}

@group(0) @binding(0) var<uniform> r: Resize;
@group(0) @binding(1) var<storage, read> src: array<f32>;
@group(0) @binding(2) var<storage, read_write> dst: array<f32>;

const WG: u32 = 64u;

struct Taps {
    i0: u32,
    i1: u32,
    lambda: f32,
}

fn taps(o: u32, insz: u32, outsz: u32) -> Taps {
    let scale = f32(insz) / f32(outsz);
    let s = max((f32(o) + 0.5) * scale - 0.5, 0.0);
    let i0 = min(u32(floor(s)), insz - 1u);
    let i1 = min(i0 + 1u, insz - 1u);
    return Taps(i0, i1, select(s - f32(i0), 0.0, i1 == i0));
}

// The weight with which output position `o` reads input position `i` along one axis.
fn weight(o: u32, i: u32, insz: u32, outsz: u32) -> f32 {
    let t = taps(o, insz, outsz);
    return select(0.0, 1.0 - t.lambda, t.i0 == i) + select(0.0, t.lambda, t.i1 == i);
}

// Outputs that may read input `i` along one axis: those whose source lies in (i − 1, i + 1).
fn reach(i: u32, insz: u32, outsz: u32) -> vec2<u32> {
    let inv = f32(outsz) / f32(insz);
    let lo = max(i32(floor((f32(i) - 0.5) * inv - 0.5)) - 1, 0);
    let hi = min(i32(ceil((f32(i) + 1.5) * inv - 0.5)) + 1, i32(outsz) - 1);
    return vec2<u32>(u32(lo), u32(max(hi, lo)));
}

fn linear(wg: vec3<u32>, nwg: vec3<u32>, li: u32) -> u32 {
    return (wg.x + wg.y * nwg.x) * WG + li;
}

@compute @workgroup_size(WG)
fn resize_forward(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                  @builtin(local_invocation_index) li: u32) {
    let idx = linear(wg, nwg, li);
    let out_slab = r.planes * r.out_h * r.out_w;
    if idx >= r.slabs * out_slab { return; }
    let slab = idx / out_slab;
    let ow = idx % r.out_w;
    let oh = (idx / r.out_w) % r.out_h;
    let od = r.dst_p0 + (idx / (r.out_w * r.out_h)) % r.planes;
    let td = taps(od, r.in_d, r.out_d);
    let th = taps(oh, r.in_h, r.out_h);
    let tw = taps(ow, r.in_w, r.out_w);
    let base = r.base0 + slab * r.src_planes * r.in_h * r.in_w;
    let ds = array<u32, 2>(td.i0 - r.src_q0, td.i1 - r.src_q0);
    let hs = array<u32, 2>(th.i0, th.i1);
    let ws = array<u32, 2>(tw.i0, tw.i1);
    let fd = array<f32, 2>(1.0 - td.lambda, td.lambda);
    let fh = array<f32, 2>(1.0 - th.lambda, th.lambda);
    let fw = array<f32, 2>(1.0 - tw.lambda, tw.lambda);
    var sum = 0.0;
    for (var a = 0u; a < 2u; a++) {
        for (var b = 0u; b < 2u; b++) {
            for (var c = 0u; c < 2u; c++) {
                sum += fd[a] * fh[b] * fw[c] * src[base + (ds[a] * r.in_h + hs[b]) * r.in_w + ws[c]];
            }
        }
    }
    dst[r.base1 + idx] = sum;
}

// Here `src` is the output gradient (out dims) and `dst` the input gradient (in dims).
@compute @workgroup_size(WG)
fn resize_backward(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
                   @builtin(local_invocation_index) li: u32) {
    let idx = linear(wg, nwg, li);
    let in_slab = r.planes * r.in_h * r.in_w;
    if idx >= r.slabs * in_slab { return; }
    let slab = idx / in_slab;
    let iw = idx % r.in_w;
    let ih = (idx / r.in_w) % r.in_h;
    let id = r.dst_p0 + (idx / (r.in_w * r.in_h)) % r.planes;
    let rd = reach(id, r.in_d, r.out_d);
    let rh = reach(ih, r.in_h, r.out_h);
    let rw = reach(iw, r.in_w, r.out_w);
    let base = r.base0 + slab * r.src_planes * r.out_h * r.out_w;
    var sum = 0.0;
    for (var od = rd.x; od <= rd.y; od++) {
        let fd = weight(od, id, r.in_d, r.out_d);
        if fd == 0.0 { continue; }
        for (var oh = rh.x; oh <= rh.y; oh++) {
            let fh = weight(oh, ih, r.in_h, r.out_h);
            if fh == 0.0 { continue; }
            for (var ow = rw.x; ow <= rw.y; ow++) {
                let fw = weight(ow, iw, r.in_w, r.out_w);
                if fw != 0.0 {
                    sum += fd * fh * fw * src[base + ((od - r.src_q0) * r.out_h + oh) * r.out_w + ow];
                }
            }
        }
    }
    dst[r.base1 + idx] = sum;
}
