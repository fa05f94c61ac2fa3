//! Op parameters and the shape rules they imply, shared by the CPU reference and the GPU kernels.

use crate::{Error, Result};

/// Stride and zero padding of a convolution per spatial axis (D, H, W); 2D ops use D = 1 with
/// stride 1 and padding 0 on that axis.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ConvParams {
    pub stride: [usize; 3],
    pub padding: [usize; 3],
}

impl ConvParams {
    pub const fn conv2d(stride: usize, padding: usize) -> Self {
        ConvParams { stride: [1, stride, stride], padding: [0, padding, padding] }
    }

    pub const fn conv3d(stride: usize, padding: usize) -> Self {
        ConvParams { stride: [stride; 3], padding: [padding; 3] }
    }
}

/// The index relation of a (transposed) convolution, resolved for concrete shapes, always in 3D
/// form. For a convolution, input position `i = o·s − p + k`; for a transposed convolution the roles
/// swap: output position `o = i·s − p + k`. `big` is the side with `·s`-spaced taps (the input of a
/// convolution, the output of a transposed one).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ConvGeometry {
    pub batch: usize,
    /// Channels on the input side of the op.
    pub in_channels: usize,
    /// Channels on the output side of the op.
    pub out_channels: usize,
    pub in_dims: [usize; 3],
    pub out_dims: [usize; 3],
    pub kernel: [usize; 3],
    pub stride: [usize; 3],
    pub padding: [usize; 3],
}

/// Views an NCHW or NCDHW shape as (N, C, [D, H, W]).
pub fn spatial3(shape: &[usize]) -> Option<(usize, usize, [usize; 3])> {
    match *shape {
        [n, c, h, w] => Some((n, c, [1, h, w])),
        [n, c, d, h, w] => Some((n, c, [d, h, w])),
        _ => None,
    }
}

fn kernel3(w: &[usize]) -> [usize; 3] {
    match *w {
        [_, _, kh, kw] => [1, kh, kw],
        [_, _, kd, kh, kw] => [kd, kh, kw],
        _ => unreachable!("checked by caller"),
    }
}

impl ConvGeometry {
    /// `x` is (N, Ci, …), `w` is (Co, Ci, k…) as PyTorch's `Conv2d/3d.weight`.
    pub fn conv(x: &[usize], w: &[usize], p: ConvParams) -> Result<Self> {
        let g = Self::checked("conv", x, w, p, w.get(1), w.first())?;
        let mut out = [0; 3];
        for (a, o) in out.iter_mut().enumerate() {
            let padded = g.in_dims[a] + 2 * p.padding[a];
            if padded < g.kernel[a] {
                return Err(Error::shape(
                    "conv",
                    format!("input {x:?} padded by {:?} is smaller than kernel {:?}", p.padding, g.kernel),
                ));
            }
            *o = (padded - g.kernel[a]) / p.stride[a] + 1;
        }
        Ok(ConvGeometry { out_dims: out, ..g })
    }

    /// `x` is (N, Ci, …), `w` is (Ci, Co, k…) as PyTorch's `ConvTranspose2d/3d.weight`.
    pub fn conv_transpose(x: &[usize], w: &[usize], p: ConvParams) -> Result<Self> {
        let g = Self::checked("conv_transpose", x, w, p, w.first(), w.get(1))?;
        let mut out = [0; 3];
        for (a, o) in out.iter_mut().enumerate() {
            let full = (g.in_dims[a] - 1) * p.stride[a] + g.kernel[a];
            if full <= 2 * p.padding[a] {
                return Err(Error::shape(
                    "conv_transpose",
                    format!("padding {:?} removes the whole output", p.padding),
                ));
            }
            *o = full - 2 * p.padding[a];
        }
        Ok(ConvGeometry { out_dims: out, ..g })
    }

    fn checked(
        op: &'static str,
        x: &[usize],
        w: &[usize],
        p: ConvParams,
        w_in: Option<&usize>,
        w_out: Option<&usize>,
    ) -> Result<Self> {
        let (n, c, in_dims) =
            spatial3(x).ok_or_else(|| Error::shape(op, format!("input must be 4D or 5D, got {x:?}")))?;
        if w.len() != x.len() {
            return Err(Error::shape(op, format!("weight {w:?} does not match the rank of input {x:?}")));
        }
        if w_in != Some(&c) {
            return Err(Error::shape(op, format!("input {x:?} has {c} channels but weight {w:?} expects {w_in:?}")));
        }
        if p.stride.contains(&0) || in_dims.contains(&0) {
            return Err(Error::shape(op, format!("zero stride {:?} or empty input {x:?}", p.stride)));
        }
        Ok(ConvGeometry {
            batch: n,
            in_channels: c,
            out_channels: *w_out.unwrap(),
            in_dims,
            out_dims: [0; 3],
            kernel: kernel3(w),
            stride: p.stride,
            padding: p.padding,
        })
    }

    /// The output shape, with the input's rank.
    pub fn out_shape(&self, rank: usize) -> Vec<usize> {
        let mut s = vec![self.batch, self.out_channels];
        s.extend_from_slice(&self.out_dims[3 - (rank - 2)..]);
        s
    }
}

/// Batch-norm constants of the official code (`libs/sync_bn`): eps 1e-5, momentum 0.1.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BatchNormParams {
    pub eps: f64,
    pub momentum: f64,
}

impl Default for BatchNormParams {
    fn default() -> Self {
        BatchNormParams { eps: 1e-5, momentum: 0.1 }
    }
}

/// `F.normalize(p=1)`'s epsilon.
pub const L1_EPS: f64 = 1e-12;

/// LGA's window: radius 2 in H and W, ±1 in disparity, 3·5·5 = 75 taps.
pub const LGA_TAPS: usize = 75;

/// SGA's weights per direction and pixel.
pub const SGA_WEIGHTS: usize = 5;
/// SGA's directions in the official order: down, up, right, left.
pub const SGA_DIRECTIONS: usize = 4;
