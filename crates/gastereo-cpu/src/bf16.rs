//! bfloat16 GEMMs for the convolutions: both operands rounded to bf16 (nearest, ties to even) as
//! they are packed, products of pairs accumulated in f32 by AVX-512 BF16's `vdpbf16ps`, the result
//! written in f32. CPUs without AVX-512 BF16 (or with `GASTEREO_PORTABLE_BF16` set) round the same
//! way and multiply in f32: the same numbers up to the order of the sums, so every machine checks
//! the numerics.
//!
//! The precision is a property of a [`crate::Cpu`]'s pool: its threads carry it ([`set`]), so the
//! convolutions that run on them read it where they call their GEMM ([`current`]).

use std::cell::Cell;
use std::sync::OnceLock;

/// The arithmetic of the convolutions' GEMMs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Precision {
    #[default]
    F32,
    /// Operands rounded to bf16, sums in f32.
    Bf16,
}

impl Precision {
    pub fn name(self) -> &'static str {
        match self {
            Precision::F32 => "f32",
            Precision::Bf16 => "bf16",
        }
    }
}

impl std::str::FromStr for Precision {
    type Err = String;
    fn from_str(s: &str) -> Result<Precision, String> {
        match s {
            "f32" => Ok(Precision::F32),
            "bf16" => Ok(Precision::Bf16),
            _ => Err(format!("{s:?}: f32 or bf16")),
        }
    }
}

thread_local! {
    static PRECISION: Cell<Precision> = const { Cell::new(Precision::F32) };
}

/// The precision of the convolutions run on this thread.
pub fn current() -> Precision {
    PRECISION.with(Cell::get)
}

/// Sets the precision of the convolutions run on this thread (a pool's start handler sets it on
/// each of its threads).
pub fn set(p: Precision) {
    PRECISION.with(|c| c.set(p));
}

/// Whether this CPU runs the bf16 GEMM in hardware (AVX-512 BF16), not the portable path.
pub fn native() -> bool {
    static NATIVE: OnceLock<bool> = OnceLock::new();
    *NATIVE.get_or_init(|| {
        #[cfg(target_arch = "x86_64")]
        let has = is_x86_feature_detected!("avx512f") && is_x86_feature_detected!("avx512bf16");
        #[cfg(not(target_arch = "x86_64"))]
        let has = false;
        has && std::env::var_os("GASTEREO_PORTABLE_BF16").is_none()
    })
}

/// The bits of `x` rounded to the nearest bf16, ties to even; NaN stays a (quiet) NaN.
#[inline(always)]
pub fn bits(x: f32) -> u16 {
    let b = x.to_bits();
    // Branch-free, so that the packing loops vectorize.
    let rounded = b.wrapping_add(0x7fff + ((b >> 16) & 1)) >> 16;
    let nan = (b >> 16) | 0x40;
    (if x.is_nan() { nan } else { rounded }) as u16
}

/// `x` rounded to the nearest bf16, as an f32.
#[inline(always)]
pub fn round(x: f32) -> f32 {
    f32::from_bits((bits(x) as u32) << 16)
}

/// Rows of the micro-kernel's tile (broadcast operand) and its columns (3 vectors of 16).
#[cfg(target_arch = "x86_64")]
const MR: usize = 8;
#[cfg(target_arch = "x86_64")]
const NR: usize = 48;

/// `dst = [dst +] lhs · rhs` for `m × k` and `k × n` operands given by their row and column
/// strides, into `m × n` with row stride `dst_rs` and column stride `dst_cs`, in bf16.
///
/// # Safety
/// The pointers cover the ranges their strides describe.
pub(crate) unsafe fn gemm(
    (m, n, k): (usize, usize, usize),
    (dst, dst_rs, dst_cs): (*mut f32, usize, usize),
    (lhs, lhs_rs, lhs_cs): (*const f32, usize, usize),
    (rhs, rhs_rs, rhs_cs): (*const f32, usize, usize),
    accumulate: bool,
) {
    if m == 0 || n == 0 {
        return;
    }
    #[cfg(target_arch = "x86_64")]
    if native() {
        return native_gemm((m, n, k), (dst, dst_rs, dst_cs), (lhs, lhs_rs, lhs_cs), (rhs, rhs_rs, rhs_cs), accumulate);
    }
    // The portable path: the rounded operands multiplied in f32.
    let a: Vec<f32> = (0..m * k).map(|i| round(*lhs.add((i / k) * lhs_rs + (i % k) * lhs_cs))).collect();
    let b: Vec<f32> = (0..k * n).map(|i| round(*rhs.add((i / n) * rhs_rs + (i % n) * rhs_cs))).collect();
    crate::im2col::gemm_rm(m, n, k, dst, dst_rs, dst_cs, a.as_ptr(), k, 1, b.as_ptr(), n, 1, accumulate);
}

/// Two bf16 in one lane, the even k below: `vdpbf16ps`'s pairs.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn pair(lo: f32, hi: f32) -> u32 {
    bits(lo) as u32 | (bits(hi) as u32) << 16
}

#[cfg(target_arch = "x86_64")]
unsafe fn native_gemm(
    (m, n, k): (usize, usize, usize),
    dst: (*mut f32, usize, usize),
    lhs: (*const f32, usize, usize),
    rhs: (*const f32, usize, usize),
    accumulate: bool,
) {
    gemm_packed(&PackedLhs::new((m, k), lhs), n, dst, rhs, accumulate);
}

/// An `m × k` left operand rounded and packed for the micro-kernel once, for GEMMs that reuse it
/// (a convolution's weights, over every row of its output).
#[cfg(target_arch = "x86_64")]
pub(crate) struct PackedLhs {
    /// Blocks of MR rows: [block][pair][row], zero past m and k.
    a: Vec<u32>,
    m: usize,
    k: usize,
}

#[cfg(target_arch = "x86_64")]
impl PackedLhs {
    /// # Safety
    /// `lhs` covers the `m × k` range its strides describe.
    pub(crate) unsafe fn new((m, k): (usize, usize), (lhs, rs, cs): (*const f32, usize, usize)) -> PackedLhs {
        let kp = k.div_ceil(2);
        let mut a = vec![0u32; m.div_ceil(MR) * kp * MR];
        for r in 0..m {
            let (block, i) = (r / MR, r % MR);
            let at = |kk: usize| if kk < k { *lhs.add(r * rs + kk * cs) } else { 0.0 };
            for p in 0..kp {
                a[(block * kp + p) * MR + i] = pair(at(2 * p), at(2 * p + 1));
            }
        }
        PackedLhs { a, m, k }
    }
}

/// `dst = [dst +] lhs · rhs` for a packed `lhs` ([`gemm`] with AVX-512 BF16).
///
/// # Safety
/// As [`gemm`]'s, and the CPU has AVX-512 BF16 ([`native`]).
#[cfg(target_arch = "x86_64")]
pub(crate) unsafe fn gemm_packed(
    lhs: &PackedLhs,
    n: usize,
    (dst, dst_rs, dst_cs): (*mut f32, usize, usize),
    (rhs, rhs_rs, rhs_cs): (*const f32, usize, usize),
    accumulate: bool,
) {
    let (m, k) = (lhs.m, lhs.k);
    let kp = k.div_ceil(2);
    // The packed columns, reused: fresh pages for every call would cost more than the products.
    let mut b = PACKED.take();
    b.clear();
    b.resize(kp * NR, 0);
    for j0 in (0..n).step_by(NR) {
        let cols = NR.min(n - j0);
        // rhs columns j0.. as [pair][column], zero past n and k.
        for p in 0..kp {
            let row = &mut b[p * NR..][..NR];
            let (even, odd) = (2 * p, (2 * p + 1 < k).then_some(2 * p + 1));
            if rhs_cs == 1 {
                let r0 = std::slice::from_raw_parts(rhs.add(even * rhs_rs + j0), cols);
                let r1 = odd.map(|o| std::slice::from_raw_parts(rhs.add(o * rhs_rs + j0), cols));
                pack_rows(&mut row[..cols], r0, r1);
            } else {
                let at = |kk: Option<usize>, j: usize| kk.map_or(0.0, |kk| *rhs.add(kk * rhs_rs + (j0 + j) * rhs_cs));
                row[..cols].iter_mut().enumerate().for_each(|(j, v)| *v = pair(at(Some(even), j), at(odd, j)));
            }
            row[cols..].fill(0);
        }
        for block in 0..m.div_ceil(MR) {
            let rows = MR.min(m - block * MR);
            let out = (dst.add(block * MR * dst_rs + j0 * dst_cs), dst_rs, dst_cs);
            micro_kernel(&lhs.a[block * kp * MR..][..kp * MR], (b.as_ptr(), NR), kp, out, (rows, cols), accumulate);
        }
    }
    PACKED.set(b);
}

/// `rows` rows of `len` values (row `r` at `row(r)`) rounded and packed as pairs of consecutive
/// rows, [pair][column], into `out` (with NR values of padding after the last pair, which the
/// micro-kernel may read): a panel that GEMMs read at several column offsets, packed once.
///
/// # Safety
/// Each `row(r)` covers `len` values.
#[cfg(target_arch = "x86_64")]
pub(crate) unsafe fn pack_panel(out: &mut Vec<u32>, rows: usize, len: usize, row: impl Fn(usize) -> *const f32) {
    let kp = rows.div_ceil(2);
    out.clear();
    out.resize(kp * len + NR, 0);
    for p in 0..kp {
        let r0 = std::slice::from_raw_parts(row(2 * p), len);
        let r1 = (2 * p + 1 < rows).then(|| std::slice::from_raw_parts(row(2 * p + 1), len));
        pack_rows(&mut out[p * len..][..len], r0, r1);
    }
}

/// `dst = [dst +] lhs · rhs` where `rhs` is columns `col0..col0 + n` of a panel packed by
/// [`pack_panel`] with rows of `len`.
///
/// # Safety
/// As [`gemm_packed`]'s; `col0 + n ≤ len`, and the panel has `lhs`'s k rows.
#[cfg(target_arch = "x86_64")]
pub(crate) unsafe fn gemm_on_panel(
    lhs: &PackedLhs,
    n: usize,
    (dst, dst_rs, dst_cs): (*mut f32, usize, usize),
    (panel, len, col0): (&[u32], usize, usize),
    accumulate: bool,
) {
    let kp = lhs.k.div_ceil(2);
    debug_assert!(panel.len() >= kp * len + NR && col0 + n <= len);
    for j0 in (0..n).step_by(NR) {
        let cols = NR.min(n - j0);
        let b = (panel.as_ptr().add(col0 + j0), len);
        for block in 0..lhs.m.div_ceil(MR) {
            let rows = MR.min(lhs.m - block * MR);
            let out = (dst.add(block * MR * dst_rs + j0 * dst_cs), dst_rs, dst_cs);
            micro_kernel(&lhs.a[block * kp * MR..][..kp * MR], b, kp, out, (rows, cols), accumulate);
        }
    }
}

#[cfg(target_arch = "x86_64")]
thread_local! {
    static PACKED: Cell<Vec<u32>> = const { Cell::new(Vec::new()) };
}

/// `out[j] = pair(r0[j], r1[j])` (r1 absent: 0), 16 columns at a time: [`bits`] in vector
/// registers.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn pack_rows(out: &mut [u32], r0: &[f32], r1: Option<&[f32]>) {
    use std::arch::x86_64::*;
    // The rounded f32 bits of 16 values, the bf16 in the high half.
    let rounded = |x: __m512| {
        let b = _mm512_castps_si512(x);
        let lsb = _mm512_and_si512(_mm512_srli_epi32(b, 16), _mm512_set1_epi32(1));
        let r = _mm512_add_epi32(b, _mm512_add_epi32(lsb, _mm512_set1_epi32(0x7fff)));
        let nan = _mm512_cmp_ps_mask(x, x, _CMP_UNORD_Q);
        _mm512_mask_mov_epi32(r, nan, _mm512_or_si512(b, _mm512_set1_epi32(0x40_0000)))
    };
    let high = _mm512_set1_epi32(0xffff_0000u32 as i32);
    let n = out.len();
    for j in (0..n).step_by(16) {
        let lanes = (n - j).min(16);
        let mask: __mmask16 = if lanes == 16 { 0xffff } else { (1u16 << lanes) - 1 };
        let lo = _mm512_srli_epi32(rounded(_mm512_maskz_loadu_ps(mask, r0.as_ptr().add(j))), 16);
        let hi = match r1 {
            Some(r1) => _mm512_and_si512(rounded(_mm512_maskz_loadu_ps(mask, r1.as_ptr().add(j))), high),
            None => _mm512_setzero_si512(),
        };
        _mm512_mask_storeu_epi32(out.as_mut_ptr().add(j) as *mut _, mask, _mm512_or_si512(lo, hi));
    }
}

/// `dst = [dst +] a · b` for MR rows of packed pairs `a` ([pair][row]) and NR columns `b`
/// ([pair][column], pairs `b_stride` apart; NR readable from each), of which the first
/// `rows × cols` are written.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512bf16")]
unsafe fn micro_kernel(
    a: &[u32],
    (b, b_stride): (*const u32, usize),
    kp: usize,
    (dst, rs, cs): (*mut f32, usize, usize),
    (rows, cols): (usize, usize),
    accumulate: bool,
) {
    use std::arch::x86_64::*;
    debug_assert!(a.len() >= kp * MR);
    let mut acc = [[_mm512_setzero_ps(); 3]; MR];
    let (pa, pb) = (a.as_ptr(), b);
    for p in 0..kp {
        let bv: [__m512bh; 3] =
            std::array::from_fn(|v| std::mem::transmute(_mm512_loadu_si512(pb.add(p * b_stride + 16 * v) as *const _)));
        for (i, row) in acc.iter_mut().enumerate() {
            let av: __m512bh = std::mem::transmute(_mm512_set1_epi32(*pa.add(p * MR + i) as i32));
            for (v, r) in row.iter_mut().enumerate() {
                *r = _mm512_dpbf16_ps(*r, av, bv[v]);
            }
        }
    }
    if cs == 1 {
        // Straight into the rows, the last vector masked to the columns there are.
        for (i, row) in acc.iter().enumerate().take(rows) {
            for (v, r) in row.iter().enumerate() {
                let lanes = cols.saturating_sub(16 * v).min(16);
                if lanes == 0 {
                    break;
                }
                let mask: __mmask16 = if lanes == 16 { 0xffff } else { (1u16 << lanes) - 1 };
                let o = dst.add(i * rs + 16 * v);
                let y = if accumulate { _mm512_add_ps(_mm512_maskz_loadu_ps(mask, o), *r) } else { *r };
                _mm512_mask_storeu_ps(o, mask, y);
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

#[cfg(test)]
mod tests {
    use super::*;
    use gastereo_core::SeededRng;

    /// A convolution (and a transposed one) on a pool in bf16 is the f32 one of the rounded
    /// operands, up to the order of the sums: the pool's threads carry the precision, the weights
    /// packed per chunk of input channels and kernel column (per parity class when transposed).
    #[test]
    fn a_convolution_in_bf16_is_the_f32_one_of_the_rounded_operands() {
        use gastereo_core::{ConvParams, Tensor};
        let mut rng = SeededRng::new(4);
        let cases: [(&[usize], &[usize], ConvParams, bool); 6] = [
            (&[1, 5, 7, 23], &[6, 5, 3, 3], ConvParams::conv2d(1, 1), false),
            (&[1, 3, 8, 29], &[8, 3, 5, 5], ConvParams::conv2d(3, 2), false),
            (&[1, 3, 5, 9, 11], &[4, 3, 3, 3, 3], ConvParams::conv3d(2, 1), false),
            (&[2, 40, 6, 70], &[16, 40, 3, 3], ConvParams::conv2d(1, 1), false),
            (&[1, 7, 5, 13], &[7, 5, 4, 4], ConvParams::conv2d(2, 1), true),
            (&[1, 4, 3, 5, 6], &[4, 3, 3, 4, 4], ConvParams::conv3d(2, 1), true),
        ];
        let rounded = |t: &Tensor| Tensor::from_vec(t.shape(), t.data().iter().map(|&v| round(v)).collect());
        for (shape, w_shape, p, transposed) in cases {
            let (x, w) = (rng.uniform(shape, -1.0, 1.0), rng.uniform(w_shape, -1.0, 1.0));
            let run = |x: &Tensor, w: &Tensor| match transposed {
                true => crate::conv_transpose::conv_transpose(x, w, p).unwrap(),
                false => crate::conv::conv(x, w, p).unwrap(),
            };
            let want = run(&rounded(&x), &rounded(&w));
            let f32 = run(&x, &w);
            let got = crate::Cpu::with_precision(2, Precision::Bf16).install(|| run(&x, &w));
            let worst = |a: &Tensor| a.data().iter().zip(got.data()).map(|(u, v)| (u - v).abs()).fold(0.0, f32::max);
            let k = (w.numel() / w_shape[usize::from(transposed)]) as f32;
            assert!(worst(&want) <= 1e-5 * k.sqrt(), "{shape:?}: {} from the rounded operands' f32", worst(&want));
            let from_f32 = worst(&f32);
            assert!(from_f32 > 0.0 && from_f32 <= 4.0 * 2f32.powi(-8) * k.sqrt(), "{shape:?}: {from_f32} from f32");
        }
    }

    #[test]
    fn rounding_is_to_nearest_even() {
        // 1 + 2^-8 lies halfway between bf16 1 and 1 + 2^-7: ties go to the even (1).
        assert_eq!(round(1.0 + 2f32.powi(-8)), 1.0);
        assert_eq!(round(1.0 + 3.0 * 2f32.powi(-8)), 1.0 + 2.0 * 2f32.powi(-7));
        assert_eq!(round(1.0 + 2f32.powi(-8) + 2f32.powi(-20)), 1.0 + 2f32.powi(-7));
        assert_eq!(round(-2.5), -2.5);
        assert!(round(f32::NAN).is_nan());
        assert_eq!(round(f32::INFINITY), f32::INFINITY);
    }

    /// `lhs · rhs` in f64 of the rounded operands, and of the unrounded ones.
    fn reference(a: &[f32], b: &[f32], (m, n, k): (usize, usize, usize)) -> (Vec<f64>, Vec<f64>) {
        let dot = |i: usize, j: usize, f: &dyn Fn(f32) -> f32| -> f64 {
            (0..k).map(|kk| f(a[i * k + kk]) as f64 * f(b[kk * n + j]) as f64).sum()
        };
        let rounded = (0..m * n).map(|x| dot(x / n, x % n, &round)).collect();
        let exact = (0..m * n).map(|x| dot(x / n, x % n, &|v| v)).collect();
        (rounded, exact)
    }

    #[test]
    fn gemm_matches_the_rounded_product_at_odd_sizes() {
        println!("bf16 GEMM in hardware: {}", native());
        let mut rng = SeededRng::new(9);
        for (m, n, k) in [(1, 1, 1), (8, 48, 2), (13, 61, 7), (16, 100, 289), (33, 7, 64)] {
            let a = rng.uniform(&[m * k], -1.0, 1.0).data().to_vec();
            let b = rng.uniform(&[k * n], -1.0, 1.0).data().to_vec();
            let (rounded, exact) = reference(&a, &b, (m, n, k));
            let mut dst = vec![f32::NAN; m * n * 2];
            // Written with column strides 1 and 2 into a dirty buffer, then accumulated onto itself.
            for (cs, accumulate) in [(1, false), (1, true), (2, false), (2, true)] {
                if !accumulate {
                    dst.fill(f32::NAN);
                }
                unsafe {
                    gemm((m, n, k), (dst.as_mut_ptr(), cs * n, cs), (a.as_ptr(), k, 1), (b.as_ptr(), n, 1), accumulate)
                };
                let times = if accumulate { 2.0 } else { 1.0 };
                for x in 0..m * n {
                    let got = dst[(x / n) * cs * n + (x % n) * cs] as f64;
                    let want = times * rounded[x];
                    assert!(
                        (got - want).abs() <= 1e-5 * (1.0 + want.abs()) * (k as f64).sqrt(),
                        "{m}×{n}×{k}: {got} {want}"
                    );
                    // bf16's own error: 2^-9 per operand, a sum of k products of random signs.
                    let err = (got - times * exact[x]).abs();
                    assert!(err <= 4.0 * 2f64.powi(-8) * (k as f64).sqrt(), "{m}×{n}×{k}: {err} from f32");
                }
            }
        }
    }
}
