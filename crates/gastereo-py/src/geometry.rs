//! Depth and point clouds from a disparity map and the rig's calibration, as `infer --depth` and
//! `--points` make them.

use crate::errors::guarded;
use crate::files::{from_numpy, to_numpy};
use crate::inputs::Image;
use gastereo_io::camera::Camera;
use gastereo_io::{outputs, ply};
use numpy::PyArray2;
use pyo3::prelude::*;
use std::path::PathBuf;

fn camera(
    calib: Option<PathBuf>,
    kitti_cameras: (usize, usize),
    focal: Option<f64>,
    baseline: Option<f64>,
    doffs: f64,
    what: &str,
) -> gastereo_core::Result<Camera> {
    Camera::from_options(calib.as_deref(), kitti_cameras, focal, baseline, doffs, what)
}

/// The depth of `disparity` (H×W): focal × baseline / (disparity + doffs) in the baseline's unit,
/// +inf where there is none. The calibration is `focal` (px) and `baseline` (and `doffs`, px), or
/// `calib`, a Middlebury calib.txt (mm) or a KITTI calib_cam_to_cam.txt (m, cameras `kitti_cameras`).
#[pyfunction]
#[pyo3(signature = (disparity, focal=None, baseline=None, doffs=0.0, calib=None, kitti_cameras=(2, 3)))]
pub fn depth<'py>(
    py: Python<'py>,
    disparity: &Bound<'py, PyAny>,
    focal: Option<f64>,
    baseline: Option<f64>,
    doffs: f64,
    calib: Option<PathBuf>,
    kitti_cameras: (usize, usize),
) -> PyResult<Bound<'py, PyArray2<f32>>> {
    let disp = from_numpy(disparity)?;
    let z = py
        .detach(|| guarded(|| Ok(camera(calib, kitti_cameras, focal, baseline, doffs, "depth()")?.depth_map(&disp))))?;
    Ok(to_numpy(py, z))
}

/// Writes the point cloud of `disparity` (H×W) as binary PLY to `path`: x y z in the left camera's
/// coordinates (x right, y down, z forward, in the baseline's unit) and the colour of `left` (a
/// path or an array of the map's size) for every pixel with a depth (a NaN disparity has none:
/// `disp[conf < t] = nan` leaves out the unconfident); returns how many points. The calibration
/// as for `depth`.
#[pyfunction]
#[pyo3(signature = (path, disparity, left, focal=None, baseline=None, doffs=0.0, calib=None, kitti_cameras=(2, 3)))]
#[allow(clippy::too_many_arguments)]
pub fn write_ply(
    py: Python<'_>,
    path: PathBuf,
    disparity: &Bound<'_, PyAny>,
    left: &Bound<'_, PyAny>,
    focal: Option<f64>,
    baseline: Option<f64>,
    doffs: f64,
    calib: Option<PathBuf>,
    kitti_cameras: (usize, usize),
) -> PyResult<usize> {
    let disp = from_numpy(disparity)?;
    let left = Image::of("left", left)?;
    py.detach(|| {
        guarded(|| {
            outputs::check_file("write_ply", &path)?;
            let camera = camera(calib, kitti_cameras, focal, baseline, doffs, "write_ply()")?;
            ply::write(&path, &disp, &left.decode()?, &camera)
        })
    })
}
