//! `gastereo.Model`: a loaded model kept warm across calls; and the models `gastereo.infer`
//! keeps for the settings it was called with.

use crate::errors::guarded;
use crate::files::to_numpy;
use crate::inputs::Pair;
use gastereo_core::Tensor;
use gastereo_infer::{Device, Model as Loaded, Options, Precision};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::{Arc, LazyLock, Mutex, MutexGuard};

/// A loaded model, shared by the Python objects and the cache that hold it; one inference at a
/// time runs on it.
type Shared = Arc<Mutex<Loaded>>;

/// The models `gastereo.infer` loaded, by their options; the oldest goes past this many.
const CACHED: usize = 4;
static CACHE: LazyLock<Mutex<Vec<(String, Shared)>>> = LazyLock::new(Mutex::default);

/// A lock that a panic while it was held does not spoil (the panic became an exception).
fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}

/// The library's options from Python's arguments.
pub fn options(
    model: Option<PathBuf>,
    max_disp: Option<usize>,
    scale: Option<f32>,
    device: &str,
    threads: Option<usize>,
    precision: &str,
) -> PyResult<Options> {
    let device: Device = device.parse().map_err(|e| PyValueError::new_err(format!("device {e}")))?;
    let precision: Precision = precision.parse().map_err(|e| PyValueError::new_err(format!("precision {e}")))?;
    if let Some(s) = scale.filter(|s| !(s.is_finite() && *s > 0.0)) {
        return Err(PyValueError::new_err(format!("scale {s}: a factor above 0")));
    }
    Ok(Options { model, max_disp, scale, device, threads: threads.unwrap_or(0), precision, ..Options::default() })
}

fn open(options: &Options) -> PyResult<Loaded> {
    guarded(|| Loaded::open(options))
}

/// The model `gastereo.infer` keeps for `options`, loaded on first use (without the GIL).
pub fn shared(py: Python<'_>, options: Options) -> PyResult<Shared> {
    py.detach(|| {
        let key = format!("{options:?}");
        let mut cache = lock(&CACHE);
        if let Some((_, model)) = cache.iter().find(|(k, _)| *k == key) {
            return Ok(model.clone());
        }
        let model = Arc::new(Mutex::new(open(&options)?));
        cache.push((key, model.clone()));
        if cache.len() > CACHED {
            cache.remove(0);
        }
        Ok(model)
    })
}

/// A disparity map, its confidence if asked for, and how it was made ("range found 0–82 px …").
pub struct Run {
    pub disparity: Tensor<f32>,
    pub confidence: Option<Tensor<f32>>,
    pub how: String,
}

impl Run {
    /// The disparity, or with `confidence` the tuple (disparity, confidence), as numpy arrays.
    pub fn into_python(self, py: Python<'_>) -> PyResult<Bound<'_, PyAny>> {
        let disp = to_numpy(py, self.disparity).into_any();
        match self.confidence {
            Some(conf) => Ok((disp, to_numpy(py, conf)).into_pyobject(py)?.into_any()),
            None => Ok(disp),
        }
    }
}

/// The pair's disparity (and its confidence if `confidence`), computed without the GIL.
pub fn run(py: Python<'_>, model: &Shared, pair: Pair, confidence: bool) -> PyResult<Run> {
    py.detach(|| {
        guarded(|| {
            let (left, right) = pair.images()?;
            let mut model = lock(model);
            model.engine.set_confidence(confidence);
            let inferred = model.infer(&left, &right)?;
            let how = inferred.describe();
            Ok(Run { disparity: inferred.disparity, confidence: inferred.confidence, how })
        })
    })
}

/// A model loaded once and kept on its device: the built-in one (`path=None`) or weights from
/// a file (safetensors, or an official GA-Net `.pth`).
///
/// `max_disp` and `scale` override the weights' range (the built-in model otherwise finds each
/// pair's); `device` is "auto" (a real GPU, else the native CPU backend), "gpu", "cpu" or "ref";
/// `threads` caps the native CPU backend's threads; `precision` is its convolutions' ("f32", or
/// "bf16": bfloat16 operands, f32 sums).
#[pyclass(module = "gastereo", frozen)]
pub struct Model {
    loaded: Shared,
    name: String,
    arch: String,
    max_disp: usize,
    device: String,
    metadata: BTreeMap<String, String>,
    last_run: Mutex<Option<String>>,
}

#[pymethods]
impl Model {
    #[new]
    #[pyo3(signature = (path=None, *, max_disp=None, scale=None, device="auto", threads=None, precision="f32"))]
    pub fn new(
        py: Python<'_>,
        path: Option<PathBuf>,
        max_disp: Option<usize>,
        scale: Option<f32>,
        device: &str,
        threads: Option<usize>,
        precision: &str,
    ) -> PyResult<Model> {
        let options = options(path, max_disp, scale, device, threads, precision)?;
        let loaded = py.detach(|| open(&options))?;
        Ok(Model {
            name: loaded.name.clone(),
            arch: loaded.arch.to_string(),
            max_disp: loaded.max_disp(),
            device: loaded.engine.device_name(),
            metadata: loaded.metadata.clone(),
            loaded: Arc::new(Mutex::new(loaded)),
            last_run: Mutex::new(None),
        })
    }

    /// The disparity of the left view, H×W float32, or with `confidence=True` the tuple
    /// (disparity, confidence) (see `gastereo.infer`).
    #[pyo3(signature = (left, right, *, confidence=false))]
    fn infer<'py>(
        &self,
        py: Python<'py>,
        left: &Bound<'py, PyAny>,
        right: &Bound<'py, PyAny>,
        confidence: bool,
    ) -> PyResult<Bound<'py, PyAny>> {
        let pair = Pair::of(left, right)?;
        let done = run(py, &self.loaded, pair, confidence)?;
        *lock(&self.last_run) = Some(done.how.clone());
        done.into_python(py)
    }

    /// The architecture's name: "ganet-1r2", "ganet-deep", "ganet11", "ganet-7", … (README's list).
    #[getter]
    fn arch(&self) -> &str {
        &self.arch
    }

    /// The largest disparity it covers, in the pair's pixels: the given range, else the model's
    /// own (a pair whose range the built-in model finds may run with more).
    #[getter]
    fn max_disp(&self) -> usize {
        self.max_disp
    }

    /// Where it runs: "native CPU (2 threads)", the GPU adapter's name, "CPU reference".
    #[getter]
    fn device(&self) -> &str {
        &self.device
    }

    /// What the weights record of themselves (name, training, settings), as strings.
    #[getter]
    fn metadata(&self) -> BTreeMap<String, String> {
        self.metadata.clone()
    }

    /// "the built-in gastereo-…" or the weights' path.
    #[getter]
    fn name(&self) -> &str {
        &self.name
    }

    /// How the last pair ran ("range found 0–82 px (…), run at 1.75× (192 there)"), or None.
    #[getter]
    fn last_run(&self) -> Option<String> {
        lock(&self.last_run).clone()
    }

    fn __repr__(&self) -> String {
        format!("<gastereo.Model {} ({}) on {}>", self.name, self.arch, self.device)
    }
}
