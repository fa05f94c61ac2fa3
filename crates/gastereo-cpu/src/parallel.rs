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

/// `e^x` for `x ≤ 0` (the arguments softmin makes), within 1 ulp of `f32::exp`, in plain
/// arithmetic that vectorizes (the standard library's `exp` is a call per element): `x = n·ln 2 + r`
/// with `|r| ≤ ln 2 / 2`, a degree-7 polynomial for `e^r`, `2^n` built in the exponent bits.
/// Below −87 (where `e^x` is no longer a normal float) it gives 0.
#[inline(always)]
pub(crate) fn exp_nonpositive(x: f32) -> f32 {
    const LOG2E: f32 = std::f32::consts::LOG2_E;
    // ln 2 split so that n·LN2_HI is exact for |n| < 2^9.
    const LN2_HI: f32 = 0.693_145_75;
    const LN2_LO: f32 = 1.428_606_8e-6;
    // Round to nearest by adding and removing 1.5·2^23 (`round` is a library call without SSE4.1).
    const ROUND: f32 = 12_582_912.0;
    let xc = x.max(-87.0);
    let shifted = xc * LOG2E + ROUND;
    let n = shifted - ROUND;
    let r = (xc - n * LN2_HI) - n * LN2_LO;
    let p = 1.0
        + r * (1.0
            + r * (0.5
                + r * (1.0 / 6.0 + r * (1.0 / 24.0 + r * (1.0 / 120.0 + r * (1.0 / 720.0 + r * (1.0 / 5040.0)))))));
    // n, an integer in [−126, 0], sits in the low bits of `shifted` (whose ulp is 1): integer
    // arithmetic on the bits, which vectorizes, where `n as i32` (saturating) would not.
    let n_bits = shifted.to_bits().wrapping_sub(ROUND.to_bits());
    let scale = f32::from_bits(n_bits.wrapping_add(127) << 23);
    // NaN stays NaN (a broken input must reach the loss, not vanish in the clamp).
    if x.is_nan() {
        x
    } else if x < -87.0 {
        0.0
    } else {
        p * scale
    }
}

#[cfg(test)]
mod tests {
    /// Against the standard library on a dense grid of [−90, 0].
    #[test]
    fn exp_nonpositive_is_within_1_ulp() {
        let (mut worst, mut worst_ulp) = (0.0f32, 0);
        for i in 0..=900_000 {
            let x = -(i as f32) * 1e-4;
            let (got, want) = (super::exp_nonpositive(x), x.exp());
            if x >= -87.0 {
                let ulp = (want.to_bits() as i64 - got.to_bits() as i64).abs();
                assert!(ulp <= 1, "exp({x}) = {got}, std says {want} ({ulp} ulp)");
                worst_ulp = worst_ulp.max(ulp);
                worst = worst.max(((got - want) / want).abs());
            } else {
                assert!(got == 0.0 && want < 1.7e-38, "exp({x}) = {got}");
            }
        }
        assert!(super::exp_nonpositive(f32::NAN).is_nan());
        println!("exp_nonpositive: max relative error {worst:.2e}, {worst_ulp} ulp");
    }
}
