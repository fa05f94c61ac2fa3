use crate::common::{ConvCase, ConvFamily};
use gastereo_core::ConvParams;

const CONV: ConvFamily = ConvFamily {
    fwd32: gastereo_ref::conv::conv,
    bwd32: gastereo_ref::conv::conv_backward,
    fwd64: gastereo_ref::conv::conv,
    bwd64: gastereo_ref::conv::conv_backward,
    gpu_fwd: gastereo_gpu::conv::conv,
    gpu_bwd: gastereo_gpu::conv::conv_backward,
    cpu_fwd: gastereo_cpu::conv::conv,
    cpu_bwd: gastereo_cpu::conv::conv_backward,
};

#[test]
fn conv_gradcheck_2d() {
    CONV.gradcheck("conv2d k3 s1 p1", &[2, 3, 5, 4], &[2, 3, 3, 3], ConvParams::conv2d(1, 1));
    CONV.gradcheck("conv2d k3 s2 p1", &[1, 2, 7, 6], &[3, 2, 3, 3], ConvParams::conv2d(2, 1));
    CONV.gradcheck("conv2d k5 s3 p2", &[1, 2, 8, 7], &[2, 2, 5, 5], ConvParams::conv2d(3, 2));
}

#[test]
fn conv_gradcheck_3d() {
    CONV.gradcheck("conv3d k3 s1 p1", &[1, 2, 3, 4, 5], &[2, 2, 3, 3, 3], ConvParams::conv3d(1, 1));
    CONV.gradcheck("conv3d k3 s2 p1", &[2, 2, 3, 5, 4], &[3, 2, 3, 3, 3], ConvParams::conv3d(2, 1));
}

#[test]
fn conv_matches_pytorch() {
    CONV.torch_check("conv");
}

const CASES_2D: &[ConvCase] = &[
    ("conv2d k3 s1 p1", &[2, 5, 9, 13], &[6, 5, 3, 3], ConvParams::conv2d(1, 1), 40),
    ("conv2d k3 s2 p1", &[2, 6, 10, 7], &[7, 6, 3, 3], ConvParams::conv2d(2, 1), 41),
    ("conv2d k5 s3 p2", &[1, 3, 11, 16], &[5, 3, 5, 5], ConvParams::conv2d(3, 2), 42),
    ("conv2d H=1", &[1, 2, 1, 9], &[3, 2, 3, 3], ConvParams::conv2d(1, 1), 43),
];

const CASES_3D: &[ConvCase] = &[
    ("conv3d k3 s1 p1", &[1, 4, 3, 7, 9], &[5, 4, 3, 3, 3], ConvParams::conv3d(1, 1), 44),
    ("conv3d k3 s2 p1", &[2, 3, 5, 6, 7], &[6, 3, 3, 3, 3], ConvParams::conv3d(2, 1), 45),
    ("conv3d D=1", &[1, 3, 1, 5, 6], &[2, 3, 3, 3, 3], ConvParams::conv3d(1, 1), 46),
    ("conv3d D=2 W=1", &[1, 2, 2, 5, 1], &[3, 2, 3, 3, 3], ConvParams::conv3d(1, 1), 47),
    // 11 output channels: one full block of 8 and a partial one; 19 columns: two of 8 and 3.
    ("conv3d 11 ch W=19", &[1, 3, 2, 3, 19], &[11, 3, 3, 3, 3], ConvParams::conv3d(1, 1), 48),
];

#[test]
fn conv_gpu_2d_matches_ref() {
    CONV.gpu_check(CASES_2D);
}

#[test]
fn conv_gpu_3d_matches_ref() {
    CONV.gpu_check(CASES_3D);
}

#[test]
fn conv_cpu_2d_matches_ref() {
    CONV.cpu_check(CASES_2D);
}

#[test]
fn conv_cpu_3d_matches_ref() {
    CONV.cpu_check(CASES_3D);
    // Planes larger than the tiny-binding GPU's slab limit, so CPU only: more columns than one
    // CPU tile (256) with a partial last tile; a row of whole SIMD vectors; 150 input channels of
    // 100-wide rows, gathered in four chunks (38, 38, 38, 36) of the 160 KiB panel.
    CONV.cpu_check(&[
        ("conv3d W=100 tiles", &[1, 2, 2, 7, 100], &[3, 2, 3, 3, 3], ConvParams::conv3d(1, 1), 49),
        // One output channel (as GA-Net's last 3D convolutions): rows accumulated without gemm.
        ("conv3d to 1 channel", &[1, 4, 3, 5, 21], &[1, 4, 3, 3, 3], ConvParams::conv3d(1, 1), 37),
        // A row of 32: whole SIMD vectors, written in place rather than through a padded tile.
        ("conv3d W=32", &[1, 3, 2, 3, 32], &[5, 3, 3, 3, 3], ConvParams::conv3d(1, 1), 38),
        ("conv3d 150 ch panel chunks", &[1, 150, 2, 3, 100], &[4, 150, 3, 3, 3], ConvParams::conv3d(1, 1), 39),
    ]);
}

/// `Conv2x`'s concatenation read in place by the convolution after it (chunks stay within a part).
#[test]
fn conv_gpu_of_concat_matches_ref() {
    use crate::common::{assert_close, gpus, uniform32};
    let (a, b) = (uniform32(140, &[2, 5, 3, 4, 7], -1.0, 1.0), uniform32(141, &[2, 3, 3, 4, 7], -1.0, 1.0));
    let w = uniform32(142, &[4, 8, 3, 3, 3], -1.0, 1.0);
    let p = ConvParams::conv3d(1, 1);
    let want = gastereo_ref::conv::conv(&gastereo_ref::elementwise::concat(&[&a, &b]).unwrap(), &w, p).unwrap();
    for gpu in gpus() {
        let (ad, bd, wd) = (gpu.upload(&a).unwrap(), gpu.upload(&b).unwrap(), gpu.upload(&w).unwrap());
        let got = gastereo_gpu::conv::conv_of_concat(gpu, &[&ad, &bd], &wd, p).unwrap();
        assert_close("conv of a concatenation", gpu, &gpu.download(&got).unwrap(), &want, 1e-4, 1e-4);
    }
}

/// A weight gradient summed over a large map (130 × 128 positions): one dispatch per 4096
/// positions; a single long sum left the results unwritten on lavapipe. Default binding limit only
/// (one plane is larger than the 2 KiB test device's binding). Tolerance 1e-3 + 1e-4 relative: each
/// value sums 16 640 products of up to 1 in f32.
#[test]
fn conv_gpu_weight_grad_sums_large_maps() {
    use crate::common::{assert_close, gpus, uniform32};
    let (x, w, gy) = (
        uniform32(60, &[1, 2, 130, 128], -1.0, 1.0),
        uniform32(61, &[3, 2, 3, 3], -1.0, 1.0),
        uniform32(62, &[1, 3, 130, 128], -1.0, 1.0),
    );
    let p = ConvParams::conv2d(1, 1);
    let want = gastereo_ref::conv::conv_backward_weight(&x, w.shape(), &gy, p).unwrap();
    let gpu = gpus()[0];
    let (xd, wd, gyd) = (gpu.upload(&x).unwrap(), gpu.upload(&w).unwrap(), gpu.upload(&gy).unwrap());
    let got = gastereo_gpu::conv::conv_backward_weight(gpu, &xd, &wd, &gyd, p).unwrap();
    assert_close("conv2d weight grad 130×128", gpu, &gpu.download(&got).unwrap(), &want, 1e-3, 1e-4);
}

/// Both weight-gradient variants forced on every case, whatever the adapter would pick. The 5×5
/// case is wider than the blocked kernel takes, so it checks the fall-back to the per-tap kernel.
#[test]
fn conv_gpu_weight_grad_variants_match_ref() {
    use crate::common::{assert_close, gpus, uniform32};
    use gastereo_gpu::conv::WeightGradVariant;
    for &(name, x, w, p, seed) in CASES_2D.iter().chain(CASES_3D) {
        let (xh, wh) = (uniform32(seed, x, -1.0, 1.0), uniform32(seed + 1, w, -1.0, 1.0));
        let y = gastereo_ref::conv::conv(&xh, &wh, p).unwrap();
        let gy = uniform32(seed + 2, y.shape(), -1.0, 1.0);
        let want = gastereo_ref::conv::conv_backward_weight(&xh, w, &gy, p).unwrap();
        for gpu in gpus() {
            let (xd, wd, gyd) = (gpu.upload(&xh).unwrap(), gpu.upload(&wh).unwrap(), gpu.upload(&gy).unwrap());
            for variant in [WeightGradVariant::PerTap, WeightGradVariant::Blocked] {
                let got = gastereo_gpu::conv::conv_backward_weight_with(gpu, &xd, &wd, &gyd, p, variant).unwrap();
                let label = format!("{name} weight grad {variant:?}");
                assert_close(&label, gpu, &gpu.download(&got).unwrap(), &want, 1e-4, 1e-4);
            }
        }
    }
}

/// Both forward variants forced on every case, whatever the adapter would pick; the last case
/// spans two channel tiles (40 > 32) and three position tiles (130 > 2 × 64) of the tiled kernel,
/// with a reduction depth (81) that is not a whole number of its steps.
#[test]
fn conv_gpu_forward_variants_match_ref() {
    use crate::common::{assert_close, gpus, uniform32};
    use gastereo_gpu::conv::ForwardVariant;
    let tiles: &[ConvCase] =
        &[("conv3d 40 ch 130 positions", &[1, 3, 2, 5, 13], &[40, 3, 3, 3, 3], ConvParams::conv3d(1, 1), 50)];
    for &(name, x, w, p, seed) in CASES_2D.iter().chain(CASES_3D).chain(tiles) {
        let (xh, wh) = (uniform32(seed, x, -1.0, 1.0), uniform32(seed + 1, w, -1.0, 1.0));
        let want = gastereo_ref::conv::conv(&xh, &wh, p).unwrap();
        for gpu in gpus() {
            let (xd, wd) = (gpu.upload(&xh).unwrap(), gpu.upload(&wh).unwrap());
            for variant in [ForwardVariant::Blocked, ForwardVariant::Tiled] {
                let got = gastereo_gpu::conv::conv_with(gpu, &xd, &wd, p, variant).unwrap();
                let label = format!("{name} forward {variant:?}");
                assert_close(&label, gpu, &gpu.download(&got).unwrap(), &want, 1e-4, 1e-4);
            }
        }
    }
}
