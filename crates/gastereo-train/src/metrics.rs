//! The standard stereo metrics over pixels with ground truth (finite, > 0): end-point error,
//! bad-1/2/3 (percent of pixels off by more than 1, 2, 3 px) and KITTI's D1 (off by more than 3 px
//! and more than 5 % of the truth).

/// Sums over the valid pixels of one or more frames.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Sums {
    pub pixels: u64,
    pub abs_err: f64,
    pub bad: [u64; 3],
    pub d1: u64,
}

/// The metrics of some sums.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Metrics {
    pub epe: f64,
    pub bad1: f64,
    pub bad2: f64,
    pub bad3: f64,
    pub d1: f64,
}

/// The sums of `disp` against `gt` (same length).
pub fn sums(disp: &[f32], gt: &[f32]) -> Sums {
    let mut s = Sums::default();
    for (&d, &g) in disp.iter().zip(gt) {
        if !(g.is_finite() && g > 0.0) {
            continue;
        }
        let e = (d - g).abs() as f64;
        s.pixels += 1;
        s.abs_err += e;
        for (k, b) in s.bad.iter_mut().enumerate() {
            *b += (e > (k + 1) as f64) as u64;
        }
        s.d1 += (e > 3.0 && e > 0.05 * g as f64) as u64;
    }
    s
}

impl Sums {
    pub fn add(&mut self, o: &Sums) {
        self.pixels += o.pixels;
        self.abs_err += o.abs_err;
        for k in 0..3 {
            self.bad[k] += o.bad[k];
        }
        self.d1 += o.d1;
    }

    /// NaN everywhere when there is no valid pixel.
    pub fn metrics(&self) -> Metrics {
        let n = self.pixels as f64;
        let pct = |c: u64| 100.0 * c as f64 / n;
        Metrics {
            epe: self.abs_err / n,
            bad1: pct(self.bad[0]),
            bad2: pct(self.bad[1]),
            bad3: pct(self.bad[2]),
            d1: pct(self.d1),
        }
    }
}

/// The mean of each metric over frames (frames without valid pixels left out).
pub fn frame_mean(frames: &[Metrics]) -> Metrics {
    let valid: Vec<&Metrics> = frames.iter().filter(|m| m.epe.is_finite()).collect();
    let mean = |f: fn(&Metrics) -> f64| valid.iter().map(|m| f(m)).sum::<f64>() / valid.len() as f64;
    Metrics {
        epe: mean(|m| m.epe),
        bad1: mean(|m| m.bad1),
        bad2: mean(|m| m.bad2),
        bad3: mean(|m| m.bad3),
        d1: mean(|m| m.d1),
    }
}
