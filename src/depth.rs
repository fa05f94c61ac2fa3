//! The calibration options of `infer --depth` and `--points`.

use gastereo_core::Result;
use gastereo_io::camera::Camera;
use std::path::PathBuf;

#[derive(clap::Args, Clone, Debug, Default)]
pub struct CameraArgs {
    /// Focal length in pixels of the pair as given (with --baseline, for --depth and --points).
    #[arg(long)]
    pub focal: Option<f64>,
    /// Distance between the cameras' centres; depth comes out in its unit.
    #[arg(long)]
    pub baseline: Option<f64>,
    /// The right principal point's x minus the left's, px (Middlebury's doffs).
    #[arg(long, default_value_t = 0.0)]
    pub doffs: f64,
    /// A Middlebury calib.txt (baseline in mm) or a KITTI calib_cam_to_cam.txt (in m), instead of
    /// --focal, --baseline and --doffs.
    #[arg(long, conflicts_with_all = ["focal", "baseline"])]
    pub calib: Option<PathBuf>,
    /// The left and right cameras of a KITTI calibration (P_rect_0L, P_rect_0R).
    #[arg(long, default_value = "2,3", value_parser = parse_pair)]
    pub kitti_cameras: (usize, usize),
}

fn parse_pair(s: &str) -> std::result::Result<(usize, usize), String> {
    let bad = || format!("{s:?}: expected L,R such as 2,3");
    let (l, r) = s.split_once(',').ok_or_else(bad)?;
    Ok((l.trim().parse().map_err(|_| bad())?, r.trim().parse().map_err(|_| bad())?))
}

impl CameraArgs {
    /// The calibration, for `what` ("--depth", "--points") that needs it.
    pub fn camera(&self, what: &str) -> Result<Camera> {
        Camera::from_options(self.calib.as_deref(), self.kitti_cameras, self.focal, self.baseline, self.doffs, what)
    }
}
