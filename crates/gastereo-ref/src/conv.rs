//! `Conv2d` / `Conv3d` without bias, as PyTorch: weight (Co, Ci, k…), zero padding.
//! A 2D convolution is the 3D one with a depth of 1.
//!
//! `y[n,o,P] = Σ_{i,k} w[o,i,k] · x[n,i,P·s − p + k]`, taps outside the input read 0.

use gastereo_core::{ConvGeometry, ConvParams, Real, Result, Tensor};

/// Every tap of a (transposed) convolution as (small index, big index, kernel index), flattened
/// over (D, H, W). The small side is the output of a convolution (the input of a transposed one); a
/// big-side position is `small · s − p + k`, and out-of-range taps are left out.
pub(crate) fn taps(small: [usize; 3], big: [usize; 3], g: &ConvGeometry) -> Vec<(usize, usize, usize)> {
    let mut out = Vec::new();
    for sd in 0..small[0] {
        for sh in 0..small[1] {
            for sw in 0..small[2] {
                let s_idx = (sd * small[1] + sh) * small[2] + sw;
                for kd in 0..g.kernel[0] {
                    for kh in 0..g.kernel[1] {
                        for kw in 0..g.kernel[2] {
                            let pos = [sd, sh, sw];
                            let k = [kd, kh, kw];
                            let mut b = [0usize; 3];
                            let inside = (0..3).all(|a| {
                                let v = (pos[a] * g.stride[a] + k[a]) as isize - g.padding[a] as isize;
                                b[a] = v as usize;
                                v >= 0 && (v as usize) < big[a]
                            });
                            if inside {
                                let b_idx = (b[0] * big[1] + b[1]) * big[2] + b[2];
                                let k_idx = (kd * g.kernel[1] + kh) * g.kernel[2] + kw;
                                out.push((s_idx, b_idx, k_idx));
                            }
                        }
                    }
                }
            }
        }
    }
    out
}

pub fn conv<T: Real>(x: &Tensor<T>, w: &Tensor<T>, p: ConvParams) -> Result<Tensor<T>> {
    let g = ConvGeometry::conv(x.shape(), w.shape(), p)?;
    let (ci, co) = (g.in_channels, g.out_channels);
    let (big, small) = (g.in_dims.iter().product::<usize>(), g.out_dims.iter().product::<usize>());
    let kn: usize = g.kernel.iter().product();
    let taps = taps(g.out_dims, g.in_dims, &g);
    let mut y = Tensor::zeros(&g.out_shape(x.shape().len()));
    let (xd, wd, yd) = (x.data(), w.data(), y.data_mut());
    for n in 0..g.batch {
        for o in 0..co {
            let yo = &mut yd[(n * co + o) * small..][..small];
            for i in 0..ci {
                let xi = &xd[(n * ci + i) * big..][..big];
                let wk = &wd[(o * ci + i) * kn..][..kn];
                for &(s, b, k) in &taps {
                    yo[s] = yo[s] + wk[k] * xi[b];
                }
            }
        }
    }
    Ok(y)
}

/// Gradients of [`conv`] for its input and its weight.
pub fn conv_backward<T: Real>(
    x: &Tensor<T>,
    w: &Tensor<T>,
    gy: &Tensor<T>,
    p: ConvParams,
) -> Result<(Tensor<T>, Tensor<T>)> {
    let g = ConvGeometry::conv(x.shape(), w.shape(), p)?;
    gastereo_core::shapes::same_shape("conv_backward", "output gradient", gy.shape(), &g.out_shape(x.shape().len()))?;
    let (ci, co) = (g.in_channels, g.out_channels);
    let (big, small) = (g.in_dims.iter().product::<usize>(), g.out_dims.iter().product::<usize>());
    let kn: usize = g.kernel.iter().product();
    let taps = taps(g.out_dims, g.in_dims, &g);
    let mut gx = Tensor::zeros(x.shape());
    let mut gw = Tensor::zeros(w.shape());
    for n in 0..g.batch {
        for o in 0..co {
            let go = &gy.data()[(n * co + o) * small..][..small];
            for i in 0..ci {
                let base_x = (n * ci + i) * big;
                let base_w = (o * ci + i) * kn;
                for &(s, b, k) in &taps {
                    let gxd = gx.data_mut();
                    gxd[base_x + b] = gxd[base_x + b] + w.data()[base_w + k] * go[s];
                    let gwd = gw.data_mut();
                    gwd[base_w + k] = gwd[base_w + k] + x.data()[base_x + b] * go[s];
                }
            }
        }
    }
    Ok((gx, gw))
}
