use crate::Tensor;

/// Seeded random tensors for tests and benchmarks: the same seed gives the same values everywhere.
pub struct SeededRng(fastrand::Rng);

impl SeededRng {
    pub fn new(seed: u64) -> Self {
        SeededRng(fastrand::Rng::with_seed(seed))
    }

    /// Uniform in [lo, hi).
    pub fn uniform(&mut self, shape: &[usize], lo: f32, hi: f32) -> Tensor<f32> {
        let n = shape.iter().product();
        Tensor::from_vec(shape, (0..n).map(|_| lo + (hi - lo) * self.0.f32()).collect())
    }

    /// Standard normal values (Box–Muller), scaled by `std`.
    pub fn normal(&mut self, shape: &[usize], std: f32) -> Tensor<f32> {
        let n = shape.iter().product();
        let mut v = Vec::with_capacity(n);
        while v.len() < n {
            let u1 = self.0.f64().max(1e-300);
            let u2 = self.0.f64();
            let r = (-2.0 * u1.ln()).sqrt();
            let t = std::f64::consts::TAU * u2;
            v.push((r * t.cos()) as f32 * std);
            if v.len() < n {
                v.push((r * t.sin()) as f32 * std);
            }
        }
        Tensor::from_vec(shape, v)
    }

    /// One value uniform in [lo, hi).
    pub fn between(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.0.f32()
    }

    /// True with probability `p`.
    pub fn chance(&mut self, p: f32) -> bool {
        self.0.f32() < p
    }

    pub fn u64(&mut self) -> u64 {
        self.0.u64(..)
    }

    pub fn usize(&mut self, range: std::ops::RangeInclusive<usize>) -> usize {
        self.0.usize(range)
    }
}
