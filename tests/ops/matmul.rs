use crate::common::{assert_close, gpus, uniform32};

/// The matmul ceiling kernel of `gastereo bench` against the reference: M and N multiples of its
/// 8×8 blocks, not of its 16×4 workgroups; any K. Tolerance 1e-5 + 1e-5 rel.
#[test]
fn matmul_gpu_matches_ref() {
    for (m, k, n) in [(8, 1, 8), (40, 7, 136), (64, 33, 128)] {
        let (a, b) = (uniform32(120, &[m, k], -1.0, 1.0), uniform32(121, &[k, n], -1.0, 1.0));
        let want = gastereo_ref::matmul::matmul(&a, &b).unwrap();
        let gpu = gpus()[0];
        let got = gastereo_gpu::matmul::matmul(gpu, &gpu.upload(&a).unwrap(), &gpu.upload(&b).unwrap()).unwrap();
        assert_close(&format!("matmul {m}×{k}×{n}"), gpu, &gpu.download(&got).unwrap(), &want, 1e-5, 1e-5);
    }
}

#[test]
fn matmul_gpu_refuses_sizes_off_its_blocks() {
    let gpu = gpus()[0];
    let (a, b) = (
        gpu.upload(&uniform32(122, &[5, 3], 0.0, 1.0)).unwrap(),
        gpu.upload(&uniform32(123, &[3, 8], 0.0, 1.0)).unwrap(),
    );
    assert!(gastereo_gpu::matmul::matmul(gpu, &a, &b).is_err());
}
