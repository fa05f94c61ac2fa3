use crate::common::{assert_close, assert_close_cpu, gpus, on_cpu, uniform32};
use gastereo_core::ConvParams;
use gastereo_ref::cost_volume_conv::conv_of_cost_volume;

/// GA-Net's 3×3×3 by kernel columns (more planes than columns; two samples) and a strided one from
/// the volume's chunks (chunks straddle the left/right halves there).
fn cases() -> [([usize; 4], usize, ConvParams); 3] {
    let p = ConvParams::conv3d(1, 1);
    [([1, 3, 4, 9], 4, p), ([2, 2, 3, 5], 7, p), ([1, 3, 4, 9], 4, ConvParams::conv3d(2, 1))]
}

/// On the 2 KiB device one output channel per dispatch. Tolerance 1e-4 + 1e-4 rel.
#[test]
fn cost_volume_conv_gpu_matches_ref() {
    for (shape, planes, p) in cases() {
        let (l, r) = (uniform32(103, &shape, -1.0, 1.0), uniform32(104, &shape, -1.0, 1.0));
        let w = uniform32(105, &[5, 2 * shape[1], 3, 3, 3], -1.0, 1.0);
        let want = conv_of_cost_volume(&l, &r, planes, &w, p).unwrap();
        for gpu in gpus() {
            let (ld, rd, wd) = (gpu.upload(&l).unwrap(), gpu.upload(&r).unwrap(), gpu.upload(&w).unwrap());
            let got = gastereo_gpu::cost_volume_conv::conv_of_cost_volume(gpu, (&ld, &rd), planes, &wd, p).unwrap();
            let name = format!("conv {p:?} of the cost volume {shape:?} D={planes}");
            assert_close(&name, gpu, &gpu.download(&got).unwrap(), &want, 1e-4, 1e-4);
        }
    }
}

/// Odd widths and more planes than columns on the native CPU backend. Tolerance 1e-4 + 1e-4 rel.
#[test]
fn cost_volume_conv_cpu_matches_ref() {
    let odd = [([1, 2, 1, 7], 9, ConvParams::conv3d(1, 1)), ([1, 3, 5, 11], 14, ConvParams::conv3d(1, 1))];
    for (shape, planes, p) in cases().into_iter().chain(odd) {
        let (l, r) = (uniform32(100, &shape, -1.0, 1.0), uniform32(101, &shape, -1.0, 1.0));
        let w = uniform32(105, &[5, 2 * shape[1], 3, 3, 3], -1.0, 1.0);
        let want = conv_of_cost_volume(&l, &r, planes, &w, p).unwrap();
        let name = format!("conv {p:?} of the cost volume {shape:?} D={planes}");
        let got =
            on_cpu(&name, || gastereo_cpu::cost_volume_conv::conv_of_cost_volume(&l, &r, planes, &w, p, None).unwrap());
        assert_close_cpu(&name, &got, &want, 1e-4, 1e-4);
    }
}
