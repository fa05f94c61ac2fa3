//! The `gastereo` Python module: GA-Net stereo matching on numpy arrays or image files, through
//! the inference library's public API (`gastereo_infer`), and adaptation (`gastereo_adapt`).

mod adapt;
mod errors;
mod files;
mod geometry;
mod inputs;
mod model;

use gastereo_infer::devices::devices as places;
use gastereo_infer::Device;
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// The disparity of the left view, H×W float32, by `model` (None: the built-in model); with
/// `confidence=True` the tuple (disparity, confidence), the confidence H×W float32 in [0, 1]:
/// the share of the model's probability within ±2 planes of each pixel's disparity.
///
/// The loaded model is kept for later calls with the same `model`, `max_disp`, `scale`,
/// `device`, `threads` and `precision`; `gastereo.Model` holds one explicitly.
#[pyfunction]
#[pyo3(signature = (left, right, *, model=None, max_disp=None, scale=None, device="auto", threads=None, precision="f32", confidence=false))]
#[allow(clippy::too_many_arguments)]
fn infer<'py>(
    py: Python<'py>,
    left: &Bound<'py, PyAny>,
    right: &Bound<'py, PyAny>,
    model: Option<std::path::PathBuf>,
    max_disp: Option<usize>,
    scale: Option<f32>,
    device: &str,
    threads: Option<usize>,
    precision: &str,
    confidence: bool,
) -> PyResult<Bound<'py, PyAny>> {
    let options = model::options(model, max_disp, scale, device, threads, precision)?;
    let pair = inputs::Pair::of(left, right)?;
    let shared = model::shared(py, options)?;
    model::run(py, &shared, pair, confidence)?.into_python(py)
}

/// Where models can run: a dict per place, GPU adapters first (as `device="auto"` prefers
/// them), then the native CPU backend and the CPU reference.
#[pyfunction]
fn devices(py: Python<'_>) -> PyResult<Vec<Bound<'_, PyDict>>> {
    places()
        .into_iter()
        .map(|d| {
            let dict = PyDict::new(py);
            let device = match d.device {
                Device::Gpu => "gpu",
                Device::Cpu => "cpu",
                Device::Ref => "ref",
                Device::Auto => "auto",
            };
            dict.set_item("device", device)?;
            dict.set_item("name", d.name)?;
            dict.set_item("type", d.kind)?;
            dict.set_item("backend", d.backend)?;
            dict.set_item("driver", d.driver)?;
            dict.set_item("threads", d.threads)?;
            Ok(dict)
        })
        .collect()
}

/// A private `XDG_RUNTIME_DIR` where the process has none (see `gastereo_infer::runtime_dir`),
/// set through `os.environ` so that Python sees it too, and removed at exit.
fn private_runtime_dir(py: Python<'_>) -> PyResult<()> {
    if let Some(dir) = gastereo_infer::runtime_dir::needed() {
        let dir = dir.to_string_lossy().into_owned();
        py.import("os")?.getattr("environ")?.set_item("XDG_RUNTIME_DIR", &dir)?;
        let rmtree = py.import("shutil")?.getattr("rmtree")?;
        py.import("atexit")?.call_method1("register", (rmtree, dir, true))?;
    }
    Ok(())
}

#[pymodule]
fn gastereo(m: &Bound<'_, PyModule>) -> PyResult<()> {
    private_runtime_dir(m.py())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("BUILTIN_MODEL", gastereo_infer::default_model::name().map_err(errors::to_py)?)?;
    m.add_function(wrap_pyfunction!(infer, m)?)?;
    m.add_function(wrap_pyfunction!(devices, m)?)?;
    m.add_function(wrap_pyfunction!(adapt::adapt, m)?)?;
    m.add_function(wrap_pyfunction!(files::read_disparity, m)?)?;
    m.add_function(wrap_pyfunction!(files::write_disparity, m)?)?;
    m.add_function(wrap_pyfunction!(files::colorize, m)?)?;
    m.add_function(wrap_pyfunction!(geometry::depth, m)?)?;
    m.add_function(wrap_pyfunction!(geometry::write_ply, m)?)?;
    m.add_class::<model::Model>()?;
    Ok(())
}
