//! Tensors far larger than one storage binding, on a device whose limit is lowered to 2 KiB (8 KiB
//! for LGA's 75 filter planes): each op must split them exactly, by the route GA-Net's 130–850 MiB
//! volumes take through 128 MiB bindings. Every other GPU test also runs on such a device; here the
//! sizes are asserted, so that the splits cannot silently stop being exercised.

use crate::common::{assert_close, gpus_binding, uniform32, TINY_BINDING};
use gastereo_core::{ConvParams, Tensor};

fn over(limit: u64, what: &str, t: &Tensor<f32>, times: usize) {
    let bytes = t.numel() * 4;
    assert!(bytes > times * limit as usize, "{what}: {bytes} bytes is not {times}× the {limit}-byte binding");
}

#[test]
fn binding_limit_conv3d_and_sga_volumes() {
    let [_, tiny] = gpus_binding(TINY_BINDING);
    let x = uniform32(130, &[1, 6, 3, 9, 13], -1.0, 1.0);
    let w = uniform32(131, &[10, 6, 3, 3, 3], -1.0, 1.0);
    over(TINY_BINDING, "conv3d input", &x, 4);
    let p = ConvParams::conv3d(1, 1);
    let y = gastereo_ref::conv::conv(&x, &w, p).unwrap();
    let yd = gastereo_gpu::conv::conv(tiny, &tiny.upload(&x).unwrap(), &tiny.upload(&w).unwrap(), p).unwrap();
    assert_close("conv3d over the binding", tiny, &tiny.download(&yd).unwrap(), &y, 1e-4, 1e-4);

    let cost = uniform32(132, &[1, 5, 9, 6, 7], -1.0, 1.0);
    let guid = crate::sga::guidance(133, 1, 5, 6, 7).to_f32();
    over(TINY_BINDING, "sga cost", &cost, 3);
    let (out, _) = gastereo_ref::sga::sga(&cost, &guid).unwrap();
    let (od, _) = gastereo_gpu::sga::sga(tiny, &tiny.upload(&cost).unwrap(), &tiny.upload(&guid).unwrap()).unwrap();
    assert_close("sga over the binding", tiny, &tiny.download(&od).unwrap(), &out, 1e-5, 1e-5);
}

#[test]
fn binding_limit_full_resolution_head() {
    // One channel whose single slab (the 193-plane upsampled volume) is larger than a binding.
    let [_, tiny] = gpus_binding(TINY_BINDING);
    let low = uniform32(134, &[1, 1, 65, 2, 3], -1.0, 1.0);
    let up = gastereo_ref::resize::resize(&low, &[193, 4, 6]).unwrap();
    over(TINY_BINDING, "upsampled slab", &up, 8);
    let upd = gastereo_gpu::resize::resize(tiny, &tiny.upload(&low).unwrap(), &[193, 4, 6]).unwrap();
    assert_close("trilinear 65→193 over the binding", tiny, &tiny.download(&upd).unwrap(), &up, 1e-5, 1e-5);

    let vol = up.reshape(&[1, 193, 4, 6]);
    let p = gastereo_ref::softmin::softmin(&vol).unwrap();
    let pd = gastereo_gpu::softmin::softmin(tiny, &tiny.upload(&vol).unwrap()).unwrap();
    assert_close("softmin over the binding", tiny, &tiny.download(&pd).unwrap(), &p, 1e-6, 1e-5);
    let disp = gastereo_ref::disparity_regression::disparity_regression(&p).unwrap();
    let dd = gastereo_gpu::disparity_regression::disparity_regression(tiny, &pd).unwrap();
    assert_close("regression over the binding", tiny, &tiny.download(&dd).unwrap(), &disp, 1e-4, 1e-5);
    // The windowed regression of the same probabilities (the device's, so that both pick the
    // same most probable plane).
    let want = gastereo_ref::disparity_regression::disparity_regression_window(&tiny.download(&pd).unwrap(), 4);
    let dd = gastereo_gpu::disparity_regression::disparity_regression_window(tiny, &pd, 4).unwrap();
    let name = "windowed regression over the binding";
    assert_close(name, tiny, &tiny.download(&dd).unwrap(), &want.unwrap(), 1e-4, 1e-5);

    let lga_limit = 8 << 10;
    let [_, small] = gpus_binding(lga_limit);
    let x = uniform32(135, &[1, 3, 11, 5], -1.0, 1.0);
    let f = uniform32(136, &[1, 75, 11, 5], -0.1, 0.1);
    over(lga_limit, "lga filters", &f, 2);
    let y = gastereo_ref::lga::lga2(&x, &f).unwrap();
    let yd = gastereo_gpu::lga::lga2(small, &small.upload(&x).unwrap(), &small.upload(&f).unwrap()).unwrap();
    assert_close("lga2 over the binding", small, &small.download(&yd).unwrap(), &y, 1e-5, 1e-5);
}
