//! Exact splits of big tensors into binding-sized windows.

use super::device::Gpu;
use gastereo_core::{Error, Result};

/// `(start, len)` pieces covering `0..total`, each at most `per` long.
pub fn pieces(total: usize, per: usize) -> impl Iterator<Item = (usize, usize)> {
    let per = per.max(1);
    (0..total.div_ceil(per)).map(move |i| (i * per, per.min(total - i * per)))
}

impl Gpu {
    /// How many units of `unit_elems` f32 each one window holds, at least 1; an error naming `what`
    /// where a single unit is already too big.
    pub fn units_per_window(&self, unit_elems: usize, what: &str) -> Result<usize> {
        let max = self.max_window_elems();
        if unit_elems > max {
            return Err(Error::Gpu(format!(
                "{what}: one slab of {} bytes exceeds the {}-byte storage binding limit of {}",
                unit_elems * 4,
                self.max_binding_bytes(),
                self.name()
            )));
        }
        Ok((max / unit_elems.max(1)).max(1))
    }
}

#[cfg(test)]
mod tests {
    use super::pieces;

    #[test]
    fn pieces_cover_the_range_exactly() {
        let v: Vec<_> = pieces(10, 4).collect();
        assert_eq!(v, vec![(0, 4), (4, 4), (8, 2)]);
        assert_eq!(pieces(3, 5).collect::<Vec<_>>(), vec![(0, 3)]);
        assert_eq!(pieces(0, 5).count(), 0);
    }
}
