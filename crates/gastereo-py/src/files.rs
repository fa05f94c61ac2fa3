//! Disparity maps between numpy and files (PFM, EXR, KITTI 16-bit PNG, NPY), and their pictures.

use crate::errors::guarded;
use gastereo_core::Tensor;
use gastereo_io::{colormap, disparity, outputs};
use numpy::ndarray::{Array2, Array3};
use numpy::{IntoPyArray, PyArray2, PyArray3, PyReadonlyArray2};
use pyo3::prelude::*;
use std::path::PathBuf;

/// A disparity map as a numpy array, handing the engine's buffer over without a copy.
pub fn to_numpy(py: Python<'_>, disp: Tensor<f32>) -> Bound<'_, PyArray2<f32>> {
    let (h, w) = (disp.dim(0), disp.dim(1));
    Array2::from_shape_vec((h, w), disp.into_data()).expect("a map's data is H×W").into_pyarray(py)
}

/// A 2-D float array as a disparity map (float64 is rounded to float32).
pub fn from_numpy(disp: &Bound<'_, PyAny>) -> PyResult<Tensor<f32>> {
    let (shape, data): (Vec<usize>, Vec<f32>) = if let Ok(a) = disp.extract::<PyReadonlyArray2<'_, f32>>() {
        (a.as_array().shape().to_vec(), a.as_array().iter().copied().collect())
    } else if let Ok(a) = disp.extract::<PyReadonlyArray2<'_, f64>>() {
        (a.as_array().shape().to_vec(), a.as_array().iter().map(|&v| v as f32).collect())
    } else {
        let what = match (disp.getattr("shape"), disp.getattr("dtype")) {
            (Ok(shape), Ok(dtype)) => format!("an array of {dtype} shaped {shape}"),
            _ => disp.get_type().name()?.to_string(),
        };
        return Err(pyo3::exceptions::PyValueError::new_err(format!(
            "a disparity map is a 2-D float32 or float64 array, not {what}"
        )));
    };
    Ok(Tensor::from_vec(&shape, data))
}

/// The disparity map in `path` (.pfm, .exr, .png as KITTI's d·256 with 0 unknown, .npy), H×W float32.
#[pyfunction]
pub fn read_disparity(py: Python<'_>, path: PathBuf) -> PyResult<Bound<'_, PyArray2<f32>>> {
    let disp = py.detach(|| guarded(|| disparity::read(&path)))?;
    Ok(to_numpy(py, disp))
}

/// Writes `disparity` (H×W) to `path`, whole or not at all; the format follows the extension.
#[pyfunction]
pub fn write_disparity(py: Python<'_>, path: PathBuf, disparity: &Bound<'_, PyAny>) -> PyResult<()> {
    let disp = from_numpy(disparity)?;
    py.detach(|| guarded(|| outputs::check_file("write_disparity", &path).and_then(|_| disparity::write(&path, &disp))))
}

/// `disparity` in a colour map ("kitti", "turbo", "magma", "gray"), H×W×3 uint8, over
/// `range` (lo, hi); `max_disp` gives (0, max_disp). By default: the KITTI colours from 0 to the
/// largest finite disparity. Non-finite disparities are black.
#[pyfunction]
#[pyo3(signature = (disparity, max_disp=None, colormap="kitti", range=None))]
pub fn colorize<'py>(
    py: Python<'py>,
    disparity: &Bound<'py, PyAny>,
    max_disp: Option<f32>,
    colormap: &str,
    range: Option<(f32, f32)>,
) -> PyResult<Bound<'py, PyArray3<u8>>> {
    let disp = from_numpy(disparity)?;
    let map: colormap::Colormap = colormap.parse().map_err(pyo3::exceptions::PyValueError::new_err)?;
    let span = match range {
        Some((lo, hi)) => format!("{lo}:{hi}").parse().map_err(pyo3::exceptions::PyValueError::new_err)?,
        None => colormap::Span { lo: 0.0, hi: colormap::top(max_disp, &disp) },
    };
    let (h, w) = (disp.dim(0), disp.dim(1));
    let rgb = colormap::paint(&disp, map, span);
    Ok(Array3::from_shape_vec((h, w, 3), rgb).expect("three bytes a pixel").into_pyarray(py))
}
