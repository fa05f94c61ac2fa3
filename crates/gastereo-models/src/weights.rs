//! Weights: safetensors with the official key names (with or without `module.`), the architecture
//! and maximum disparity in the metadata, strict binding to a graph, and PyTorch checkpoints
//! (`torch.save`, zip or legacy pre-1.6 format) read without Python.

use crate::{ganet, Arch};
use gastereo_core::graph::Graph;
use gastereo_core::{Error, Result, Tensor};
use safetensors::tensor::TensorView;
use safetensors::{Dtype, SafeTensors};
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

/// Named weights and what the file says about the model.
#[derive(Clone, Debug)]
pub struct Checkpoint {
    pub path: PathBuf,
    pub tensors: BTreeMap<String, Tensor<f32>>,
    pub arch: Option<Arch>,
    pub max_disp: Option<usize>,
    /// The rest of the metadata (a training checkpoint's settings and step).
    pub meta: BTreeMap<String, String>,
}

fn key(name: &str) -> String {
    name.strip_prefix("module.").unwrap_or(name).to_string()
}

/// Converts little-endian values of a float dtype to f32; `None` for other dtypes.
fn floats(dtype: Dtype, bytes: &[u8]) -> Option<Vec<f32>> {
    Some(match dtype {
        Dtype::F32 => bytes.chunks_exact(4).map(|b| f32::from_le_bytes(b.try_into().unwrap())).collect(),
        Dtype::F64 => bytes.chunks_exact(8).map(|b| f64::from_le_bytes(b.try_into().unwrap()) as f32).collect(),
        Dtype::F16 => bytes.chunks_exact(2).map(|b| half::f16::from_le_bytes([b[0], b[1]]).to_f32()).collect(),
        Dtype::BF16 => bytes.chunks_exact(2).map(|b| half::bf16::from_le_bytes([b[0], b[1]]).to_f32()).collect(),
        _ => return None,
    })
}

/// Reads a safetensors file. Float tensors of any precision become f32; `num_batches_tracked`
/// (an integer counter the official code never increments) is dropped.
pub fn load_safetensors(path: &Path) -> Result<Checkpoint> {
    let bytes = std::fs::read(path).map_err(|e| Error::file(path, e))?;
    parse_safetensors(&bytes, path)
}

/// [`load_safetensors`] of bytes already in memory (an embedded model); `path` names them in errors.
pub fn parse_safetensors(bytes: &[u8], path: &Path) -> Result<Checkpoint> {
    let st = SafeTensors::deserialize(bytes)
        .map_err(|e| Error::file(path, format!("not a valid safetensors file ({e})")))?;
    let (_, header) = SafeTensors::read_metadata(bytes).map_err(|e| Error::file(path, e))?;
    let meta = header.metadata().clone().unwrap_or_default();
    let mut tensors = BTreeMap::new();
    for (name, view) in st.tensors() {
        let k = key(&name);
        if k.ends_with("num_batches_tracked") {
            continue;
        }
        let data = floats(view.dtype(), view.data())
            .ok_or_else(|| Error::weights(path, format!("tensor {name} is {:?}, not a float type", view.dtype())))?;
        tensors.insert(k, Tensor::from_vec(view.shape(), data));
    }
    let arch = meta.get("arch").map(|a| a.parse()).transpose()?;
    let max_disp = meta
        .get("max_disp")
        .map(|m| m.parse().map_err(|_| Error::weights(path, format!("metadata max_disp {m:?} is not a number"))))
        .transpose()?;
    let meta = meta.into_iter().filter(|(k, _)| k != "arch" && k != "max_disp").collect();
    Ok(Checkpoint { path: path.to_path_buf(), tensors, arch, max_disp, meta })
}

/// Writes `ckpt` as safetensors with its architecture and maximum disparity in the metadata.
pub fn save_safetensors(path: &Path, ckpt: &Checkpoint) -> Result<()> {
    let bytes: Vec<Vec<u8>> =
        ckpt.tensors.values().map(|t| t.data().iter().flat_map(|v| v.to_le_bytes()).collect()).collect();
    let views: Vec<(String, TensorView)> = ckpt
        .tensors
        .iter()
        .zip(&bytes)
        .map(|((name, t), b)| (name.clone(), TensorView::new(Dtype::F32, t.shape().to_vec(), b).expect("sized")))
        .collect();
    let mut meta: HashMap<String, String> = ckpt.meta.clone().into_iter().collect();
    if let Some(a) = ckpt.arch {
        meta.insert("arch".to_string(), a.name().to_string());
    }
    if let Some(m) = ckpt.max_disp {
        meta.insert("max_disp".to_string(), m.to_string());
    }
    let out = safetensors::serialize(views, Some(meta)).map_err(|e| Error::file(path, e))?;
    std::fs::write(path, out).map_err(|e| Error::file(path, e))
}

/// Reads a PyTorch checkpoint: a state_dict, or a dict holding one under `state_dict` (as the
/// official `train.py` saves: `{'epoch', 'state_dict', 'optimizer'}`), in the zip or the legacy
/// format.
pub fn load_pth(path: &Path) -> Result<Checkpoint> {
    if !path.exists() {
        return Err(Error::missing(path));
    }
    parse_pth(std::fs::read(path).map_err(|e| Error::file(path, e))?, path)
}

/// How many times its own size a `.pth` file's tensors may take once read, plus 64 MiB.
pub const PTH_EXPANSION: u128 = 64;

/// [`load_pth`] of bytes already in memory; `path` names them in errors.
///
/// A tensor may view its storage with strides of 0, so a file of a few bytes can claim tensors of
/// gigabytes (reading one materializes it: a 1.6 KB file once took 12.5 GB): before any is read,
/// the tensors together must fit in [`PTH_EXPANSION`] times the file (views that overlap, as the
/// test fixtures' do, stay well within it; a saved state_dict's own tensors are 1×).
pub fn parse_pth(bytes: Vec<u8>, path: &Path) -> Result<Checkpoint> {
    let most = bytes.len() as u128 * PTH_EXPANSION + (64 << 20);
    let open = |top: Option<&str>| pytorch_reader::PytorchReader::from_bytes(bytes.clone(), top);
    let reader = open(Some("state_dict"))
        .or_else(|_| open(None))
        .map_err(|e| Error::file(path, format!("not a readable PyTorch checkpoint ({e})")))?;
    let mut tensors = BTreeMap::new();
    let mut claimed = 0u128;
    for (name, t) in reader.tensors() {
        let k = key(name);
        if k.ends_with("num_batches_tracked") {
            continue;
        }
        let (dtype, width) = match t.dtype() {
            pytorch_reader::DType::F32 => (Dtype::F32, 4),
            pytorch_reader::DType::F64 => (Dtype::F64, 8),
            pytorch_reader::DType::F16 => (Dtype::F16, 2),
            pytorch_reader::DType::BF16 => (Dtype::BF16, 2),
            other => return Err(Error::weights(path, format!("tensor {name} is {other:?}, not a float type"))),
        };
        claimed += t.shape().iter().map(|&d| d as u128).product::<u128>() * width;
        if claimed > most {
            return Err(Error::weights(
                path,
                format!(
                    "tensor {name} {:?} brings the tensors to {claimed} bytes, more than a file of {} bytes can hold",
                    t.shape(),
                    bytes.len()
                ),
            ));
        }
        let bytes = t.read().map_err(|e| Error::file(path, e))?;
        tensors.insert(k, Tensor::from_vec(t.shape(), floats(dtype, &bytes).expect("float dtype")));
    }
    Ok(Checkpoint { path: path.to_path_buf(), tensors, arch: None, max_disp: None, meta: BTreeMap::new() })
}

/// The weights `graph` needs, taken strictly from `ckpt`: a missing, misshaped or unexpected
/// tensor is an error naming it (the training-only heads of `arch` are ignored).
pub fn bind(ckpt: &Checkpoint, graph: &Graph, arch: Arch) -> Result<HashMap<String, Tensor<f32>>> {
    let mut out = HashMap::new();
    for (name, shape) in graph.params() {
        let t = ckpt
            .tensors
            .get(name)
            .ok_or_else(|| Error::weights(&ckpt.path, format!("tensor {name} {shape:?} is missing for {arch}")))?;
        if t.shape() != shape {
            return Err(Error::weights(
                &ckpt.path,
                format!("tensor {name} has shape {:?}, {arch} expects {shape:?}", t.shape()),
            ));
        }
        out.insert(name.to_string(), t.clone());
    }
    if let Some(extra) = ckpt.tensors.keys().find(|k| !out.contains_key(*k) && !ganet::unused_at_inference(arch, k)) {
        return Err(Error::weights(
            &ckpt.path,
            format!("unexpected tensor {extra} for {arch} (is it another architecture?)"),
        ));
    }
    Ok(out)
}
