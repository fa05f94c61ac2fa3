//! What the ops share to write from several threads and to reduce in a fixed order.

/// A pointer that tasks writing disjoint elements of one buffer share.
#[derive(Clone, Copy)]
pub(crate) struct Shared(*mut f32);

// SAFETY: every user writes disjoint elements from each task, and the buffer outlives the tasks.
unsafe impl Send for Shared {}
unsafe impl Sync for Shared {}

impl Shared {
    pub fn new(data: &mut [f32]) -> Self {
        Shared(data.as_mut_ptr())
    }

    pub fn ptr(self) -> *mut f32 {
        self.0
    }

    /// The `len` elements from `offset`.
    ///
    /// # Safety
    /// The range is inside the buffer and no other task touches it while the slice lives.
    #[allow(clippy::mut_from_ref)]
    pub unsafe fn slice(&self, offset: usize, len: usize) -> &mut [f32] {
        std::slice::from_raw_parts_mut(self.0.add(offset), len)
    }
}

/// How many parts a reduction is split into, whatever the number of threads: every part is
/// summed in order on one thread, then the parts are added in order, so the result does not
/// depend on the thread count.
pub(crate) const REDUCTION_PARTS: usize = 16;

/// Splits `0..count` into at most [`REDUCTION_PARTS`] contiguous ranges of near-equal length.
pub(crate) fn reduction_ranges(count: usize) -> Vec<std::ops::Range<usize>> {
    let parts = REDUCTION_PARTS.min(count).max(1);
    (0..parts).map(|p| p * count / parts..(p + 1) * count / parts).collect()
}

/// Positions of the inner axis handled by one task of [`for_blocks`].
const BLOCK: usize = 1024;

/// Runs `f(outer index, inner range)` in parallel over an (outer, len, inner) layout, so that ops
/// along the middle axis (softmin, L1 normalization, regression) vectorize over the inner one.
pub(crate) fn for_blocks(outer: usize, inner: usize, f: impl Fn(usize, std::ops::Range<usize>) + Sync + Send) {
    use rayon::prelude::*;
    let per = inner.div_ceil(BLOCK);
    (0..outer * per).into_par_iter().for_each(|t| {
        let (o, b) = (t / per, t % per);
        f(o, b * BLOCK..((b + 1) * BLOCK).min(inner));
    });
}
