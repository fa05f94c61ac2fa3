//! The shape rules of the ops, shared by the CPU reference and the GPU launchers so that both
//! accept and reject exactly the same inputs, with the same messages.

use crate::{Error, Result, LGA_TAPS, SGA_DIRECTIONS, SGA_WEIGHTS};

pub fn same_shape(op: &'static str, what: &str, a: &[usize], b: &[usize]) -> Result<()> {
    if a != b {
        return Err(Error::shape(op, format!("{what}: {a:?} vs {b:?}")));
    }
    Ok(())
}

/// Splits a shape around `axis` into (outer, axis length, inner) so that element `(o, a, i)` sits
/// at `(o · len + a) · inner + i`.
pub fn around_axis(op: &'static str, shape: &[usize], axis: usize) -> Result<(usize, usize, usize)> {
    if axis >= shape.len() {
        return Err(Error::shape(op, format!("axis {axis} out of range for shape {shape:?}")));
    }
    Ok((shape[..axis].iter().product(), shape[axis], shape[axis + 1..].iter().product()))
}

/// SGA: cost (N, C, D, H, W) and guidance (N, 20·C, H, W).
pub fn sga(cost: &[usize], guidance: &[usize]) -> Result<[usize; 5]> {
    let &[n, c, d, h, w] = cost else {
        return Err(Error::shape("sga", format!("cost must be N, C, D, H, W; got {cost:?}")));
    };
    same_shape("sga", "guidance (N, 20·C, H, W)", guidance, &[n, SGA_DIRECTIONS * SGA_WEIGHTS * c, h, w])?;
    Ok([n, c, d, h, w])
}

/// LGA: input (N, D, H, W) and filters (N, 75, H, W).
pub fn lga(x: &[usize], filters: &[usize]) -> Result<[usize; 4]> {
    let &[n, d, h, w] = x else {
        return Err(Error::shape("lga", format!("input must be N, D, H, W; got {x:?}")));
    };
    same_shape("lga", "filters (N, 75, H, W)", filters, &[n, LGA_TAPS, h, w])?;
    Ok([n, d, h, w])
}

/// Cost volume: left and right features, both (N, C, H, W).
pub fn cost_volume(left: &[usize], right: &[usize]) -> Result<[usize; 4]> {
    same_shape("cost_volume", "left and right features", left, right)?;
    match *left {
        [n, c, h, w] => Ok([n, c, h, w]),
        _ => Err(Error::shape("cost_volume", format!("features must be N, C, H, W; got {left:?}"))),
    }
}

/// Disparity regression: probabilities (N, D, H, W).
pub fn disparity_regression(p: &[usize]) -> Result<[usize; 4]> {
    match *p {
        [n, d, h, w] => Ok([n, d, h, w]),
        _ => Err(Error::shape("disparity_regression", format!("probabilities must be N, D, H, W; got {p:?}"))),
    }
}

/// Disparity confidence: probabilities (N, D, H, W) and disparities (N, H, W).
pub fn disparity_confidence(p: &[usize], disp: &[usize]) -> Result<[usize; 4]> {
    let [n, d, h, w] = disparity_regression(p)?;
    same_shape("disparity_confidence", "disparities", disp, &[n, h, w])?;
    Ok([n, d, h, w])
}

/// Resize of an NCHW or NCDHW tensor to `size`: (N·C slabs, input and output dims in 3-axis form).
/// Bilinear is (H, 1, W): the first axis is the outermost one that varies.
pub fn resize(x: &[usize], size: &[usize]) -> Result<(usize, [usize; 3], [usize; 3])> {
    let (input, out) = match (x, size) {
        (&[_, _, h, w], &[oh, ow]) => ([h, 1, w], [oh, 1, ow]),
        (&[_, _, d, h, w], &[od, oh, ow]) => ([d, h, w], [od, oh, ow]),
        _ => return Err(Error::shape("resize", format!("size {size:?} does not match input {x:?} (4D or 5D)"))),
    };
    if out.contains(&0) || input.contains(&0) {
        return Err(Error::shape("resize", format!("empty input {x:?} or output size {size:?}")));
    }
    Ok((x[0] * x[1], input, out))
}

/// Batch norm: input (N, C, …) and per-channel tensors of C; gives (N, C, spatial).
pub fn batch_norm(x: &[usize], per_channel: &[(&str, &[usize])]) -> Result<(usize, usize, usize)> {
    if x.len() < 2 {
        return Err(Error::shape("batch_norm", format!("input must be N, C, …; got {x:?}")));
    }
    for (name, shape) in per_channel {
        same_shape("batch_norm", name, shape, &[x[1]])?;
    }
    Ok((x[0], x[1], x[2..].iter().product()))
}

/// Concatenation along channels: parts of one rank that agree outside dim 1; gives the shape.
pub fn concat(parts: &[&[usize]]) -> Result<Vec<usize>> {
    let first = parts.first().ok_or_else(|| Error::shape("concat", "no inputs"))?;
    let mut shape = first.to_vec();
    shape[1] = 0;
    for p in parts {
        if p.len() != first.len() || p[0] != first[0] || p[2..] != first[2..] {
            return Err(Error::shape("concat", format!("{p:?} vs {first:?} outside dim 1")));
        }
        shape[1] += p[1];
    }
    Ok(shape)
}

/// A (M, K) and B (K, N) of a matmul: `[M, K, N]`.
pub fn matmul(a: &[usize], b: &[usize]) -> Result<[usize; 3]> {
    match (a, b) {
        (&[m, k], &[k2, n]) if k == k2 => Ok([m, k, n]),
        _ => Err(Error::shape("matmul", format!("A (M, K) and B (K, N); got {a:?} and {b:?}"))),
    }
}

/// `HxW`, e.g. `240x576`.
pub fn parse_size(s: &str) -> Result<(usize, usize)> {
    let bad = || Error::Invalid(format!("{s:?} is not a size HxW (e.g. 240x576)"));
    let (h, w) = s.split_once(['x', '×']).ok_or_else(bad)?;
    let (h, w) = (h.trim().parse().map_err(|_| bad())?, w.trim().parse().map_err(|_| bad())?);
    if h == 0 || w == 0 {
        return Err(bad());
    }
    Ok((h, w))
}
