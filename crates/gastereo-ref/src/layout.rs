//! Index helpers shared by the reference modules.

use gastereo_core::{Error, Result};

/// Splits a shape around `axis` into (outer, axis length, inner) so that element
/// `(o, a, i)` sits at `(o · len + a) · inner + i`.
pub fn around_axis(
    op: &'static str,
    shape: &[usize],
    axis: usize,
) -> Result<(usize, usize, usize)> {
    if axis >= shape.len() {
        return Err(Error::shape(
            op,
            format!("axis {axis} out of range for shape {shape:?}"),
        ));
    }
    Ok((
        shape[..axis].iter().product(),
        shape[axis],
        shape[axis + 1..].iter().product(),
    ))
}

pub fn same_shape(op: &'static str, what: &str, a: &[usize], b: &[usize]) -> Result<()> {
    if a != b {
        return Err(Error::shape(op, format!("{what}: {a:?} vs {b:?}")));
    }
    Ok(())
}
