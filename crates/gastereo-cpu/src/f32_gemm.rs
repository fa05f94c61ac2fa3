//! The f32 GEMM of the convolutions on AVX-512: the weights packed once per convolution as blocks
//! of MR rows, the right operand (a panel of gathered rows, already k rows of columns) read in
//! place, an MR × NR tile of FMA accumulators in registers. The `gemm` crate packs both operands
//! at every call, which costs a convolution's many small GEMMs (one per output row and kernel
//! column) a third of their time. CPUs without AVX-512 (or with `GASTEREO_GEMM_CRATE` set) keep the
//! `gemm` crate.

use std::sync::OnceLock;

/// Rows of the micro-kernel's tile (broadcast operand) and its columns (3 vectors of 16).
const MR: usize = 8;
const NR: usize = 48;

/// Rows of the right operand per pass of the micro-kernel at most: its NR columns of KC rows
/// (48 KiB) stay near L1 while every block of MR output rows reads them.
const KC: usize = 256;

/// Whether this CPU runs [`gemm_packed`] (AVX-512F).
pub fn native() -> bool {
    static NATIVE: OnceLock<bool> = OnceLock::new();
    *NATIVE.get_or_init(|| {
        #[cfg(target_arch = "x86_64")]
        let has = is_x86_feature_detected!("avx512f");
        #[cfg(not(target_arch = "x86_64"))]
        let has = false;
        has && std::env::var_os("GASTEREO_GEMM_CRATE").is_none()
    })
}

/// An `m × k` left operand packed for the micro-kernel once, for GEMMs that reuse it (a
/// convolution's weights, over every row of its output).
pub(crate) struct PackedLhs {
    /// Blocks of MR rows: [block][k][row], zero past m.
    a: Vec<f32>,
    m: usize,
    k: usize,
}

impl PackedLhs {
    /// # Safety
    /// `lhs` covers the `m × k` range its strides describe.
    pub(crate) unsafe fn new((m, k): (usize, usize), (lhs, rs, cs): (*const f32, usize, usize)) -> PackedLhs {
        PackedLhs::from_fn((m, k), |r, kk| *lhs.add(r * rs + kk * cs))
    }

    /// The `m × k` operand whose element (row, k) is `at(row, k)`.
    pub(crate) fn from_fn((m, k): (usize, usize), at: impl Fn(usize, usize) -> f32) -> PackedLhs {
        let mut a = vec![0f32; m.div_ceil(MR) * k * MR];
        for r in 0..m {
            let (block, i) = (r / MR, r % MR);
            for kk in 0..k {
                a[(block * k + kk) * MR + i] = at(r, kk);
            }
        }
        PackedLhs { a, m, k }
    }
}

/// A stretch of the right operand's k rows: `depth` rows of columns, the first at `start`, each
/// `stride` after the one before. A convolution's kernel columns read one panel at several
/// offsets: one stretch each, multiplied in one pass.
#[derive(Clone, Copy)]
pub(crate) struct Rows {
    pub start: *const f32,
    pub stride: usize,
    pub depth: usize,
}

/// `dst = [dst +] lhs · rhs` for a packed `lhs` and a right operand of `n` columns whose `k` rows
/// are the stretches `rhs` in order, into `m × n` with row stride `dst_rs` and column stride
/// `dst_cs`.
///
/// # Safety
/// The pointers cover the ranges their strides describe, the depths add up to `lhs`'s k, and the
/// CPU has AVX-512F ([`native`]).
#[cfg(target_arch = "x86_64")]
pub(crate) unsafe fn gemm_packed(
    lhs: &PackedLhs,
    n: usize,
    (dst, dst_rs, dst_cs): (*mut f32, usize, usize),
    rhs: &[Rows],
    accumulate: bool,
) {
    let (m, k) = (lhs.m, lhs.k);
    debug_assert_eq!(rhs.iter().map(|r| r.depth).sum::<usize>(), k);
    if k == 0 {
        if !accumulate {
            (0..m).for_each(|i| (0..n).for_each(|j| *dst.add(i * dst_rs + j * dst_cs) = 0.0));
        }
        return;
    }
    // Where each of the k rows starts: one loop over them in the micro-kernel, whose accumulators
    // a loop over the stretches would spill.
    let starts: Vec<*const f32> =
        rhs.iter().flat_map(|r| (0..r.depth).map(move |p| r.start.wrapping_add(p * r.stride))).collect();
    for j0 in (0..n).step_by(NR) {
        let cols = NR.min(n - j0);
        for k0 in (0..k).step_by(KC) {
            let depth = KC.min(k - k0);
            for block in 0..m.div_ceil(MR) {
                let rows = MR.min(m - block * MR);
                let a = &lhs.a[(block * k + k0) * MR..][..depth * MR];
                let out = (dst.add(block * MR * dst_rs + j0 * dst_cs), dst_rs, dst_cs);
                micro_kernel(a, &starts[k0..k0 + depth], j0, out, (rows, cols), accumulate || k0 > 0);
            }
        }
    }
}

/// `dst = [dst +] a · b` for MR rows `a` ([k][row]) and `cols` ≤ NR columns of `b` from column
/// `j0` of the rows that start at `starts`, of which the first `rows × cols` are written.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn micro_kernel(
    a: &[f32],
    starts: &[*const f32],
    j0: usize,
    (dst, rs, cs): (*mut f32, usize, usize),
    (rows, cols): (usize, usize),
    accumulate: bool,
) {
    use std::arch::x86_64::*;
    let lanes = |v: usize| cols.saturating_sub(16 * v).min(16);
    let mask = |v: usize| -> __mmask16 { ((1u32 << lanes(v)) - 1) as u16 };
    let masks = [mask(0), mask(1), mask(2)];
    let mut acc = [[_mm512_setzero_ps(); 3]; MR];
    let pa = a.as_ptr();
    for (p, start) in starts.iter().enumerate() {
        let row = start.add(j0);
        let bv: [__m512; 3] = std::array::from_fn(|v| _mm512_maskz_loadu_ps(masks[v], row.add(16 * v)));
        for (i, acc) in acc.iter_mut().enumerate() {
            let av = _mm512_set1_ps(*pa.add(p * MR + i));
            for (v, r) in acc.iter_mut().enumerate() {
                *r = _mm512_fmadd_ps(av, bv[v], *r);
            }
        }
    }
    if cs == 1 {
        // Straight into the rows, the vectors masked to the columns there are.
        for (i, row) in acc.iter().enumerate().take(rows) {
            for (v, r) in row.iter().enumerate() {
                if lanes(v) == 0 {
                    break;
                }
                let o = dst.add(i * rs + 16 * v);
                let y = if accumulate { _mm512_add_ps(_mm512_maskz_loadu_ps(masks[v], o), *r) } else { *r };
                _mm512_mask_storeu_ps(o, masks[v], y);
            }
        }
        return;
    }
    let mut tile = [[0f32; NR]; MR];
    for (t, row) in tile.iter_mut().zip(&acc) {
        for (v, r) in row.iter().enumerate() {
            _mm512_storeu_ps(t.as_mut_ptr().add(16 * v), *r);
        }
    }
    for (i, t) in tile.iter().enumerate().take(rows) {
        for (j, &v) in t.iter().enumerate().take(cols) {
            let o = dst.add(i * rs + j * cs);
            *o = if accumulate { *o + v } else { v };
        }
    }
}

#[cfg(all(test, target_arch = "x86_64"))]
mod tests {
    use super::*;
    use gastereo_core::SeededRng;

    #[test]
    fn packed_gemm_matches_the_f64_product_at_odd_sizes_and_strides() {
        if !native() {
            println!("no AVX-512F: the gemm crate runs instead");
            return;
        }
        let mut rng = SeededRng::new(11);
        for (m, n, k) in [(1, 1, 1), (8, 48, 2), (13, 61, 7), (16, 100, 289), (33, 7, 130), (9, 50, 600), (3, 200, 0)] {
            let a = rng.uniform(&[(m * k).max(1)], -1.0, 1.0).data().to_vec();
            // The right operand's rows 5 values longer than n, as a panel's are.
            let b_rs = n + 5;
            let b = rng.uniform(&[(k * b_rs).max(1)], -1.0, 1.0).data().to_vec();
            let want =
                |i: usize, j: usize| (0..k).map(|kk| a[i * k + kk] as f64 * b[kk * b_rs + j] as f64).sum::<f64>();
            let packed = unsafe { PackedLhs::new((m, k), (a.as_ptr(), k, 1)) };
            // Its k rows as three stretches (passes of several, or cut by KC where long).
            let (d1, d2) = ((k / 3).min(1), (k - (k / 3).min(1)) / 2);
            let stretches: Vec<Rows> = [(0, d1), (d1, d2), (d1 + d2, k - d1 - d2)]
                .into_iter()
                .map(|(k0, depth)| Rows { start: unsafe { b.as_ptr().add(k0 * b_rs) }, stride: b_rs, depth })
                .collect();
            let mut dst = vec![f32::NAN; m * n * 2];
            // Written with column strides 1 and 2 into a dirty buffer, then accumulated onto itself.
            for (cs, accumulate) in [(1, false), (1, true), (2, false), (2, true)] {
                if !accumulate {
                    dst.fill(f32::NAN);
                }
                unsafe { gemm_packed(&packed, n, (dst.as_mut_ptr(), cs * n, cs), &stretches, accumulate) };
                let times = if accumulate { 2.0 } else { 1.0 };
                for x in 0..m * n {
                    let (i, j) = (x / n, x % n);
                    let (got, want) = (dst[i * cs * n + j * cs] as f64, times * want(i, j));
                    assert!(
                        (got - want).abs() <= 1e-6 * (1.0 + want.abs()) * (k as f64 + 1.0).sqrt(),
                        "{m}×{n}×{k}: {got} {want}"
                    );
                }
            }
        }
    }
}
