//! Sparsification: the error of the pixels kept as the least confident are removed, 0 to 95 % of
//! them in steps of 5 %, against the oracle's order (the largest errors first) and a random
//! order's (whose expected curve is flat at the error of all the pixels). A confidence that means
//! something puts its area (the curve's mean) well under the random one's.

/// The fractions removed: 0, 0.05, …, 0.95.
pub const STEPS: usize = 20;

/// The pixels with ground truth (finite, > 0) of one or more frames: their confidence and error.
#[derive(Clone, Debug, Default)]
pub struct Pixels {
    conf: Vec<f32>,
    err: Vec<f32>,
}

/// One metric's curves over the fractions removed.
#[derive(Clone, Debug, PartialEq)]
pub struct Curve {
    /// The error of the kept pixels, the least confident removed.
    pub model: Vec<f64>,
    /// The same, the pixels with the largest errors removed.
    pub oracle: Vec<f64>,
    /// The error of all the pixels: a random order's expected curve, flat.
    pub random: f64,
}

impl Curve {
    /// The area under the model's curve: its mean over the fractions.
    pub fn area(&self) -> f64 {
        mean(&self.model)
    }
    pub fn oracle_area(&self) -> f64 {
        mean(&self.oracle)
    }
}

/// The curves of bad-2 (percent) and of the end-point error (px).
#[derive(Clone, Debug, PartialEq)]
pub struct Sparsification {
    pub bad2: Curve,
    pub epe: Curve,
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

/// The fraction of pixels removed at step `k`.
pub fn removed(k: usize) -> f64 {
    k as f64 / STEPS as f64
}

impl Pixels {
    /// Adds a frame's pixels: `disp`, its confidence `conf` and the ground truth `gt` (the same
    /// length).
    pub fn add(&mut self, disp: &[f32], conf: &[f32], gt: &[f32]) {
        for ((&d, &c), &g) in disp.iter().zip(conf).zip(gt) {
            if g.is_finite() && g > 0.0 {
                self.conf.push(c);
                self.err.push((d - g).abs());
            }
        }
    }

    pub fn len(&self) -> usize {
        self.err.len()
    }

    pub fn is_empty(&self) -> bool {
        self.err.is_empty()
    }

    /// The curves, or `None` without pixels.
    pub fn curves(&self) -> Option<Sparsification> {
        if self.is_empty() {
            return None;
        }
        let n = self.len();
        // Least confident first; the oracle's: largest error first. Ties keep the pixels' order.
        let mut by_conf: Vec<usize> = (0..n).collect();
        by_conf.sort_by(|&a, &b| self.conf[a].total_cmp(&self.conf[b]));
        let mut by_err: Vec<usize> = (0..n).collect();
        by_err.sort_by(|&a, &b| self.err[b].total_cmp(&self.err[a]));
        let bad2 = |e: f32| if e > 2.0 { 100.0 } else { 0.0 };
        let epe = |e: f32| f64::from(e);
        let curve = |value: &dyn Fn(f32) -> f64| Curve {
            model: kept(&by_conf, &self.err, value),
            oracle: kept(&by_err, &self.err, value),
            random: self.err.iter().map(|&e| value(e)).sum::<f64>() / n as f64,
        };
        Some(Sparsification { bad2: curve(&bad2), epe: curve(&epe) })
    }
}

/// The mean `value` of the errors of the pixels kept at each step, `order` removed from its front.
fn kept(order: &[usize], err: &[f32], value: &dyn Fn(f32) -> f64) -> Vec<f64> {
    let n = order.len();
    // suffix[k]: the sum over order[k..].
    let mut suffix = vec![0.0f64; n + 1];
    for k in (0..n).rev() {
        suffix[k] = suffix[k + 1] + value(err[order[k]]);
    }
    (0..STEPS)
        .map(|s| {
            let k = ((removed(s) * n as f64).floor() as usize).min(n - 1);
            suffix[k] / (n - k) as f64
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A confidence that orders the pixels as their errors do is the oracle; a constant one gives
    /// the random curve; one that orders them the wrong way round is worse than random.
    #[test]
    fn the_curves_of_perfect_useless_and_wrong_confidences() {
        let n = 1000;
        let err: Vec<f32> = (0..n).map(|i| (i % 97) as f32 * 0.05).collect();
        let gt = vec![10.0f32; n];
        let disp: Vec<f32> = err.iter().map(|e| 10.0 + e).collect();
        let curves_of = |conf: Vec<f32>| {
            let mut p = Pixels::default();
            p.add(&disp, &conf, &gt);
            p.curves().unwrap()
        };
        let perfect = curves_of(err.iter().map(|e| 1.0 - e / 10.0).collect());
        for c in [&perfect.bad2, &perfect.epe] {
            assert_eq!(c.model, c.oracle);
            assert!(c.area() < 0.6 * c.random, "{c:?}");
        }
        let constant = curves_of(vec![0.5; n]);
        // Ties keep the order, and the errors cycle: each kept part is close to the whole.
        assert!((constant.epe.area() - constant.epe.random).abs() < 0.05 * constant.epe.random);
        let wrong = curves_of(err.iter().map(|e| e / 10.0).collect());
        assert!(wrong.epe.area() > wrong.epe.random && wrong.bad2.area() > wrong.bad2.random);
        // Pixels without ground truth count for nothing.
        let mut p = Pixels::default();
        p.add(&[1.0, 2.0], &[0.1, 0.9], &[f32::INFINITY, 0.0]);
        assert!(p.is_empty() && p.curves().is_none());
    }
}
