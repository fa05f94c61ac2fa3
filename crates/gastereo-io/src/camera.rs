//! A rectified stereo rig's calibration, and depth from disparity: depth = focal × baseline /
//! (disparity + doffs), in the baseline's unit. From `--focal --baseline [--doffs]`, a Middlebury
//! `calib.txt` (baseline in mm) or a KITTI `calib_cam_to_cam.txt` (two of its rectified
//! projections, baseline in m).

use gastereo_core::{Error, Result, Tensor};
use std::path::Path;

/// What depth needs of a rectified pair, in pixels of the pair as it was given to `infer`.
#[derive(Clone, Debug, PartialEq)]
pub struct Camera {
    /// Focal length, px.
    pub focal: f64,
    /// Distance between the two centres, in `unit`.
    pub baseline: f64,
    /// The right principal point's x minus the left's, px (Middlebury's `doffs`; 0 for most rigs).
    pub doffs: f64,
    /// The left principal point (x, y), px; `None`: the image centre.
    pub centre: Option<(f64, f64)>,
    /// The baseline's unit, and so the depth's: "mm", "m", or "the unit of --baseline".
    pub unit: String,
}

impl Camera {
    /// From the command line: the focal length and baseline must be positive and finite.
    pub fn given(focal: f64, baseline: f64, doffs: f64) -> Result<Camera> {
        for (flag, v) in [("--focal", focal), ("--baseline", baseline)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::Invalid(format!("{flag} {v}: must be a positive number")));
            }
        }
        if !doffs.is_finite() {
            return Err(Error::Invalid(format!("--doffs {doffs}: must be a number")));
        }
        Ok(Camera { focal, baseline, doffs, centre: None, unit: "the unit of --baseline".into() })
    }

    /// The calibration as a command or a call gives it: a file (see [`Camera::from_file`]), or a
    /// focal length and a baseline (and doffs); `what` ("--depth", "depth()") names what needs it
    /// in the error where one is missing.
    pub fn from_options(
        calib: Option<&Path>,
        cameras: (usize, usize),
        focal: Option<f64>,
        baseline: Option<f64>,
        doffs: f64,
        what: &str,
    ) -> Result<Camera> {
        match (calib, focal, baseline) {
            (Some(path), _, _) => Camera::from_file(path, cameras),
            (None, Some(f), Some(b)) => Camera::given(f, b, doffs),
            (None, Some(_), None) => {
                Err(Error::Invalid(format!("{what} needs the baseline too (with the focal length)")))
            }
            (None, None, Some(_)) => {
                Err(Error::Invalid(format!("{what} needs the focal length too (with the baseline)")))
            }
            (None, None, None) => Err(Error::Invalid(format!(
                "{what} needs the calibration: a focal length in px and a baseline (--focal PX --baseline B \
                 [--doffs PX]), or a calibration file (--calib FILE)"
            ))),
        }
    }

    /// A Middlebury `calib.txt` (`cam0=[f 0 cx; 0 f cy; 0 0 1]`, `doffs=`, `baseline=` in mm),
    /// or a KITTI `calib_cam_to_cam.txt` with `cameras` (such as (2, 3), the colour pair) naming
    /// the left and right rectified projections `P_rect_0L`, `P_rect_0R`.
    pub fn from_file(path: &Path, cameras: (usize, usize)) -> Result<Camera> {
        if !path.exists() {
            return Err(Error::missing(path));
        }
        let text = std::fs::read_to_string(path).map_err(|e| Error::file(path, e))?;
        Camera::parse(&text, cameras, path)
    }

    /// [`Camera::from_file`] of a file's text already in memory; `path` names it in errors.
    pub fn parse(text: &str, cameras: (usize, usize), path: &Path) -> Result<Camera> {
        let camera = if text.contains("P_rect_") { kitti(text, cameras) } else { middlebury(text) };
        let camera = camera.map_err(|why| Error::file(path, why))?;
        if !(camera.focal > 0.0 && camera.focal.is_finite() && camera.baseline > 0.0 && camera.baseline.is_finite()) {
            return Err(Error::file(
                path,
                format!("focal length {} px and baseline {}: both must be positive", camera.focal, camera.baseline),
            ));
        }
        Ok(camera)
    }

    /// The depth of disparity `d`: +inf where it has none (unknown, or at or beyond infinity).
    pub fn depth(&self, d: f32) -> f32 {
        let shifted = d as f64 + self.doffs;
        if d.is_finite() && shifted > 0.0 {
            (self.focal * self.baseline / shifted) as f32
        } else {
            f32::INFINITY
        }
    }

    /// [`Camera::depth`] of every pixel.
    pub fn depth_map(&self, disp: &Tensor<f32>) -> Tensor<f32> {
        Tensor::from_vec(disp.shape(), disp.data().iter().map(|&d| self.depth(d)).collect())
    }

    /// The left principal point, or the centre of a `width × height` image.
    pub fn principal_point(&self, width: usize, height: usize) -> (f64, f64) {
        self.centre.unwrap_or(((width as f64 - 1.0) / 2.0, (height as f64 - 1.0) / 2.0))
    }
}

/// `key=value` lines of a Middlebury calib.txt.
fn middlebury(text: &str) -> std::result::Result<Camera, String> {
    let value = |key: &str| {
        text.lines().find_map(|l| l.trim().strip_prefix(key).and_then(|r| r.trim_start().strip_prefix('=')))
    };
    let number = |key: &str| -> std::result::Result<f64, String> {
        let v =
            value(key).ok_or_else(|| format!("no {key}= line (a Middlebury calib.txt, or KITTI's P_rect_ lines)"))?;
        v.trim().parse().map_err(|_| format!("{key}={v}: not a number"))
    };
    let cam0 = value("cam0").ok_or("no cam0= line (a Middlebury calib.txt, or KITTI's P_rect_ lines)")?;
    let k: Vec<f64> = cam0
        .trim()
        .trim_start_matches('[')
        .trim_end_matches(']')
        .split([' ', ';'])
        .filter(|s| !s.is_empty())
        .map(|s| s.parse().map_err(|_| format!("cam0={cam0}: {s:?} is not a number")))
        .collect::<std::result::Result<_, _>>()?;
    if k.len() != 9 {
        return Err(format!("cam0={cam0}: expected a 3×3 matrix"));
    }
    Ok(Camera {
        focal: k[0],
        baseline: number("baseline")?,
        doffs: number("doffs")?,
        centre: Some((k[2], k[5])),
        unit: "mm".into(),
    })
}

/// The rectified projections of a KITTI calib_cam_to_cam.txt: P = K [I | t] with t_x = −f·b for
/// a camera b to the right of camera 0, so the baseline is (P_L[3] − P_R[3]) / f.
fn kitti(text: &str, (left, right): (usize, usize)) -> std::result::Result<Camera, String> {
    let projection = |camera: usize| -> std::result::Result<Vec<f64>, String> {
        let key = format!("P_rect_{camera:02}:");
        let line = text
            .lines()
            .find_map(|l| l.trim().strip_prefix(key.as_str()))
            .ok_or_else(|| format!("no {key} line: name a camera pair the file has (--kitti-cameras, default 2,3)"))?;
        let p: Vec<f64> = line
            .split_whitespace()
            .map(|s| s.parse().map_err(|_| format!("{key} {s:?} is not a number")))
            .collect::<std::result::Result<_, _>>()?;
        if p.len() != 12 {
            return Err(format!("{key} has {} numbers, not the 12 of a 3×4 projection", p.len()));
        }
        Ok(p)
    };
    let (l, r) = (projection(left)?, projection(right)?);
    let focal = l[0];
    Ok(Camera {
        focal,
        baseline: (l[3] - r[3]) / focal,
        doffs: r[2] - l[2],
        centre: Some((l[2], l[6])),
        unit: "m".into(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn middlebury_and_kitti_calibrations_give_focal_baseline_and_doffs() {
        let m = "cam0=[3997.684 0 1176.728; 0 3997.684 1011.728; 0 0 1]\ncam1=[3997.684 0 1307.839; 0 3997.684 1011.728; 0 0 1]\ndoffs=131.111\nbaseline=193.001\nwidth=2964\nheight=1988\nndisp=280\n";
        let c = middlebury(m).unwrap();
        assert_eq!((c.focal, c.baseline, c.doffs, c.centre), (3997.684, 193.001, 131.111, Some((1176.728, 1011.728))));
        // depth = f·b / (d + doffs): the Middlebury 2014 formula, in mm.
        assert!((c.depth(100.0) as f64 - 3997.684 * 193.001 / 231.111).abs() < 1e-2);
        let k = "calib_time: 09-Jan-2012\nP_rect_02: 7.215377e+02 0.000000e+00 6.095593e+02 4.485728e+01 0.000000e+00 7.215377e+02 1.728540e+02 2.163791e-01 0.000000e+00 0.000000e+00 1.000000e+00 2.745884e-03\nP_rect_03: 7.215377e+02 0.000000e+00 6.095593e+02 -3.395242e+02 0.000000e+00 7.215377e+02 1.728540e+02 2.199936e+00 0.000000e+00 0.000000e+00 1.000000e+00 2.729905e-03\n";
        let c = kitti(k, (2, 3)).unwrap();
        // KITTI's colour cameras are 0.54 m apart.
        assert!((c.baseline - 0.5327).abs() < 1e-3, "{}", c.baseline);
        assert_eq!((c.focal, c.doffs, c.unit.as_str()), (721.5377, 0.0, "m"));
        assert!(kitti(k, (0, 1)).unwrap_err().contains("P_rect_00"));
        assert!(middlebury("width=3\n").unwrap_err().contains("cam0"));
    }

    #[test]
    fn depth_is_infinite_where_there_is_no_disparity() {
        let c = Camera::given(100.0, 0.5, 0.0).unwrap();
        assert_eq!(c.depth(10.0), 5.0);
        for d in [0.0, -1.0, f32::NAN, f32::INFINITY] {
            assert_eq!(c.depth(d), f32::INFINITY, "{d}");
        }
        assert!(Camera::given(0.0, 0.5, 0.0).unwrap_err().to_string().contains("--focal"));
        assert!(Camera::given(100.0, -2.0, 0.0).unwrap_err().to_string().contains("--baseline"));
    }
}
