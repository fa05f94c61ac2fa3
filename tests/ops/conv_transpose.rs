use crate::common::{ConvCase, ConvFamily};
use gastereo_core::ConvParams;

const CONV_TRANSPOSE: ConvFamily = ConvFamily {
    fwd32: gastereo_ref::conv_transpose::conv_transpose,
    bwd32: gastereo_ref::conv_transpose::conv_transpose_backward,
    fwd64: gastereo_ref::conv_transpose::conv_transpose,
    bwd64: gastereo_ref::conv_transpose::conv_transpose_backward,
    gpu_fwd: gastereo_gpu::conv_transpose::conv_transpose,
    gpu_bwd: gastereo_gpu::conv_transpose::conv_transpose_backward,
    cpu_fwd: gastereo_cpu::conv_transpose::conv_transpose,
    cpu_bwd: gastereo_cpu::conv_transpose::conv_transpose_backward,
};

#[test]
fn conv_transpose_gradcheck_2d() {
    CONV_TRANSPOSE.gradcheck("conv_transpose2d k4 s2 p1", &[2, 3, 3, 4], &[3, 2, 4, 4], ConvParams::conv2d(2, 1));
}

#[test]
fn conv_transpose_gradcheck_3d() {
    let p = ConvParams::conv3d(2, 1);
    CONV_TRANSPOSE.gradcheck("conv_transpose3d k(3,4,4) s2 p1", &[1, 2, 2, 3, 2], &[2, 3, 3, 4, 4], p);
}

#[test]
fn conv_transpose_matches_pytorch() {
    CONV_TRANSPOSE.torch_check("conv_transpose");
}

const CASES_2D: &[ConvCase] = &[
    ("conv_transpose2d k4 s2 p1", &[2, 5, 5, 7], &[5, 3, 4, 4], ConvParams::conv2d(2, 1), 50),
    ("conv_transpose2d H=1", &[1, 3, 1, 6], &[3, 4, 4, 4], ConvParams::conv2d(2, 1), 51),
    ("conv_transpose2d k3 s1 p1", &[1, 3, 4, 5], &[3, 2, 3, 3], ConvParams::conv2d(1, 1), 55),
];

const CASES_3D: &[ConvCase] = &[
    ("conv_transpose3d k(3,4,4) s2 p1", &[1, 4, 3, 4, 5], &[4, 3, 3, 4, 4], ConvParams::conv3d(2, 1), 52),
    ("conv_transpose3d D=1", &[2, 3, 1, 3, 3], &[3, 2, 3, 4, 4], ConvParams::conv3d(2, 1), 53),
    ("conv_transpose3d D=2 W=1", &[1, 3, 2, 4, 1], &[3, 2, 3, 4, 4], ConvParams::conv3d(2, 1), 54),
    // 9 output channels: a block of 8 and one; 19 columns per phase: two blocks of 8 and 3.
    ("conv_transpose3d 9 ch W=19", &[1, 3, 1, 2, 19], &[3, 9, 3, 4, 4], ConvParams::conv3d(2, 1), 56),
];

#[test]
fn conv_transpose_gpu_2d_matches_ref() {
    CONV_TRANSPOSE.gpu_check(CASES_2D);
}

#[test]
fn conv_transpose_gpu_3d_matches_ref() {
    CONV_TRANSPOSE.gpu_check(CASES_3D);
}

#[test]
fn conv_transpose_cpu_2d_matches_ref() {
    CONV_TRANSPOSE.cpu_check(CASES_2D);
}

#[test]
fn conv_transpose_cpu_3d_matches_ref() {
    CONV_TRANSPOSE.cpu_check(CASES_3D);
}
