use crate::common::{gradcheck, uniform};
use gastereo_core::Tensor;
use gastereo_ref::l1_normalize::l1_normalize;
use gastereo_ref::sga::*;

/// Random guidance (N, 20·C, H, W), L1-normalized over each group of 5 like `SGABlock`.
pub fn guidance(seed: u64, n: usize, c: usize, h: usize, w: usize) -> Tensor<f64> {
    let raw = uniform(seed, &[n, 4 * c, 5, h, w], -1.0, 1.0);
    l1_normalize(&raw, 2).unwrap().reshape(&[n, 20 * c, h, w])
}

#[test]
fn sga_gradcheck() {
    for [n, c, d, h, w] in [[1, 2, 4, 3, 5], [2, 1, 1, 2, 3], [1, 1, 3, 1, 4], [1, 1, 2, 4, 1]] {
        let cost = uniform(26, &[n, c, d, h, w], -1.0, 1.0);
        let g = guidance(27, n, c, h, w);
        gradcheck(
            &format!("sga {:?}", [n, c, d, h, w]),
            &[cost, g],
            |t| sga(&t[0], &t[1]).unwrap().0,
            |t, gy| {
                let (_, mask) = sga(&t[0], &t[1]).unwrap();
                let (gc, gg) = sga_backward(&t[0], &t[1], &mask, gy).unwrap();
                vec![gc, gg]
            },
            1e-7,
        );
    }
}

/// The clean recurrence of the official kernel for one direction, written out for a single column.
#[test]
fn sga_down_matches_the_written_recurrence() {
    let (d, h) = (3, 3);
    let cost = uniform(28, &[1, 1, d, h, 1], -1.0, 1.0);
    let mut g = guidance(29, 1, 1, h, 1);
    // Make "down" win everywhere by making the other directions' weights tiny.
    for ch in 5..20 {
        for y in 0..h {
            g.data_mut()[ch * h + y] = 0.0;
        }
    }
    let c = |d: usize, y: usize| cost.data()[d * h + y];
    let w = |k: usize, y: usize| g.data()[k * h + y];
    let mut a = vec![vec![0.0; d]; h];
    for y in 0..h {
        for z in 0..d {
            a[y][z] = if y == 0 {
                c(z, 0) * (0..5).map(|k| w(k, 0)).sum::<f64>()
            } else {
                let prev = &a[y - 1];
                let kmax = (0..d).fold(0, |b, i| if prev[b] < prev[i] { i } else { b });
                w(0, y) * c(z, y)
                    + w(1, y) * prev[z]
                    + w(2, y) * if z >= 1 { prev[z - 1] } else { c(z, y) }
                    + w(3, y) * if z + 1 < d { prev[z + 1] } else { c(z, y) }
                    + w(4, y) * prev[kmax]
            };
        }
    }
    let (out, mask) = sga(&cost, &g).unwrap();
    for y in 0..h {
        for z in 0..d {
            let (o, m) = (out.data()[z * h + y], mask[z * h + y]);
            // With zero weights the other directions give 0; down wins where it is positive.
            let expect = if a[y][z] > 0.0 { a[y][z] } else { 0.0 };
            assert!((o - expect).abs() < 1e-12, "y {y} d {z}: {o} vs {expect}");
            assert_eq!(m == 0, a[y][z] >= 0.0);
        }
    }
}

mod gpu {
    use super::guidance;
    use crate::common::{assert_close, gpus, uniform32};
    use gastereo_gpu::sga as g;
    use gastereo_ref::sga as r;

    /// Forward (value and winning direction), inference's forward (value only) and both gradients,
    /// by every variant. Tolerances: forward 1e-5 abs + 1e-5 rel (same operation order as the reference); gradients
    /// 1e-4 abs + 1e-4 rel (sums over D in another order).
    fn check(shape: [usize; 5], seed: u64) {
        let [n, c, _, h, w] = shape;
        let cost = uniform32(seed, &shape, -1.0, 1.0);
        let guid = guidance(seed + 1, n, c, h, w).to_f32();
        let (out, mask) = r::sga(&cost, &guid).unwrap();
        let gy = uniform32(seed + 2, &shape, -1.0, 1.0);
        let (gc, gg) = r::sga_backward(&cost, &guid, &mask, &gy).unwrap();
        let mask_f = gastereo_core::Tensor::from_vec(&shape, mask.iter().map(|&m| m as f32).collect());
        let name = format!("sga {shape:?}");
        let variants = [g::SgaVariant::Workgroup, g::SgaVariant::Lines, g::SgaVariant::Subgroup];
        for (gpu, variant) in gpus().into_iter().flat_map(|g| variants.map(|v| (g, v))) {
            // Without subgroups the variant would run as Workgroup, and its kernels go untested.
            let has = gpu.subgroup_sizes().is_some();
            assert!(variant != g::SgaVariant::Subgroup || has, "{} reports no subgroups", gpu.name());
            let name = format!("{name} ({variant:?})");
            let (cd, gd, gyd) = (gpu.upload(&cost).unwrap(), gpu.upload(&guid).unwrap(), gpu.upload(&gy).unwrap());
            let (od, md) = g::sga_with(gpu, &cd, &gd, variant).unwrap();
            assert_close(&format!("{name} forward"), gpu, &gpu.download(&od).unwrap(), &out, 1e-5, 1e-5);
            assert_close(&format!("{name} mask"), gpu, &gpu.download(&md).unwrap(), &mask_f, 0.0, 0.0);
            let inference = g::sga_max_with(gpu, &cd, &gd, variant).unwrap();
            assert_close(&format!("{name} inference"), gpu, &gpu.download(&inference).unwrap(), &out, 1e-5, 1e-5);
            let (gcd, ggd) = g::sga_backward_with(gpu, (&cd, &gd, &md, &gyd), variant).unwrap();
            assert_close(&format!("{name} cost grad"), gpu, &gpu.download(&gcd).unwrap(), &gc, 1e-4, 1e-4);
            assert_close(&format!("{name} guidance grad"), gpu, &gpu.download(&ggd).unwrap(), &gg, 1e-4, 1e-4);
        }
    }

    #[test]
    fn sga_gpu_matches_ref() {
        check([1, 2, 4, 3, 5], 60);
        check([2, 3, 7, 5, 9], 61);
        check([1, 1, 1, 4, 3], 62);
        check([1, 2, 3, 1, 6], 63);
        check([1, 2, 2, 5, 1], 64);
        check([1, 1, 70, 2, 3], 65);
        // In lavapipe's 8-wide subgroups: 3 disparities per lane, the 7th lane's block partial and
        // the 8th empty (D = 70 above: 9 per lane, the last partial).
        check([1, 2, 20, 3, 5], 66);
    }
}

/// Forward (value and winning direction), inference and both gradients on the native CPU
/// backend; forward 1e-5 abs + 1e-5 rel, gradients 1e-4 abs + 1e-4 rel.
#[test]
fn sga_cpu_matches_ref() {
    use crate::common::{assert_close_cpu, on_cpu, uniform32};
    use gastereo_cpu::sga as c;
    use gastereo_ref::sga as r;
    // 19 rows: more than one 16-row block of the transposition for the horizontal directions.
    let shapes = [
        [1, 2, 4, 3, 5],
        [2, 3, 7, 5, 9],
        [1, 1, 1, 4, 3],
        [1, 2, 3, 1, 6],
        [1, 2, 2, 5, 1],
        [1, 1, 70, 2, 3],
        [1, 2, 5, 19, 7],
    ];
    for (seed, shape) in (60..).zip(shapes) {
        let [n, ch, _, h, w] = shape;
        let cost = uniform32(seed, &shape, -1.0, 1.0);
        let guid = guidance(seed + 1, n, ch, h, w).to_f32();
        let (out, mask) = r::sga(&cost, &guid).unwrap();
        let gy = uniform32(seed + 2, &shape, -1.0, 1.0);
        let (gc, gg) = r::sga_backward(&cost, &guid, &mask, &gy).unwrap();
        let name = format!("sga {shape:?}");
        let (cout, cmask) = on_cpu(&name, || c::sga(&cost, &guid).unwrap());
        assert_close_cpu(&format!("{name} forward"), &cout, &out, 1e-5, 1e-5);
        assert_eq!(cmask, mask, "{name}: winning directions");
        assert_eq!(on_cpu(&name, || c::sga_inference(&cost, &guid, None).unwrap()), cout, "{name}: inference");
        // With a batch norm and ReLU applied as each slab is done: the same as after it.
        let (scale, shift): (Vec<f32>, Vec<f32>) = (0..ch).map(|k| (0.5 + k as f32, 0.25 - k as f32 * 0.5)).unzip();
        let e = gastereo_cpu::im2col::Epilogue { scale: scale.clone(), shift: shift.clone(), relu: true };
        let plane = shape[2] * h * w;
        let after = Tensor::from_vec(
            &shape,
            cout.data()
                .iter()
                .enumerate()
                .map(|(i, &v)| (v * scale[(i / plane) % ch] + shift[(i / plane) % ch]).max(0.0))
                .collect(),
        );
        let fused = on_cpu(&name, || c::sga_inference(&cost, &guid, Some(&e)).unwrap());
        assert_close_cpu(&format!("{name} with its batch norm and ReLU"), &fused, &after, 0.0, 0.0);
        let (cgc, cgg) = on_cpu(&name, || c::sga_backward(&cost, &guid, &mask, &gy).unwrap());
        assert_close_cpu(&format!("{name} cost grad"), &cgc, &gc, 1e-4, 1e-4);
        assert_close_cpu(&format!("{name} guidance grad"), &cgg, &gg, 1e-4, 1e-4);
    }
}
