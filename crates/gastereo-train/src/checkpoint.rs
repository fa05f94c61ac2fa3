//! A training run on disk: `checkpoint.safetensors` (weights, optimizer buffers, step and the
//! run's settings in the metadata) and `model.safetensors` (the weights alone, loadable by
//! `gastereo infer --model`), each written to a temporary file and renamed, so a crash never
//! leaves a torn file.

use crate::optim::{Kind, Optimizer, Schedule};
use gastereo_core::files::atomically;
use gastereo_core::shapes::parse_size;
use gastereo_core::{Error, Result, Tensor};
use gastereo_data::synth::Mix;
use gastereo_models::weights::{load_safetensors, save_safetensors, Checkpoint};
use gastereo_models::Arch;
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

/// Everything that decides what a run computes (a resumed run keeps these).
#[derive(Clone, Debug, PartialEq)]
pub struct Settings {
    pub arch: Arch,
    pub max_disp: usize,
    pub data: String,
    pub crop: (usize, usize),
    pub batch: usize,
    pub accumulate: usize,
    pub optimizer: Kind,
    pub lr: Schedule,
    pub seed: u64,
    pub save_every: u64,
    /// Photometric augmentation of every pair (`--augment`).
    pub augment: bool,
    /// Synthetic scenes rendered smaller by up to this factor and up-sampled back (`--zoom`).
    pub zoom: f32,
    /// The shares of synthetic scenes with a near plant, in perspective, built in 3D, with thin
    /// structures and through real cameras (`--near`, `--perspective`, `--solid`, `--thin`,
    /// `--camera`).
    pub mix: Mix,
}

impl Settings {
    fn to_meta(&self) -> BTreeMap<String, String> {
        let (optimizer, momentum) = match self.optimizer {
            Kind::Adam { .. } => ("adam", 0.0),
            Kind::Sgd { momentum } => ("sgd", momentum),
        };
        let drops: Vec<String> = self.lr.drops.iter().map(|(s, f)| format!("{s}:{f}")).collect();
        [
            ("data", self.data.clone()),
            ("crop", format!("{}x{}", self.crop.0, self.crop.1)),
            ("batch", self.batch.to_string()),
            ("accumulate", self.accumulate.to_string()),
            ("optimizer", optimizer.to_string()),
            ("momentum", momentum.to_string()),
            ("lr", self.lr.base.to_string()),
            ("lr_drops", drops.join(",")),
            ("seed", self.seed.to_string()),
            ("save_every", self.save_every.to_string()),
            ("augment", self.augment.to_string()),
            ("zoom", self.zoom.to_string()),
            ("near", self.mix.near.to_string()),
            ("perspective", self.mix.perspective.to_string()),
            ("solid", self.mix.solid.to_string()),
            ("thin", self.mix.thin.to_string()),
            ("camera", self.mix.camera.to_string()),
        ]
        .into_iter()
        .map(|(k, v)| (format!("train.{k}"), v))
        .collect()
    }

    fn from_meta(ckpt: &Checkpoint) -> Result<Settings> {
        let bad = |what: &str| Error::file(&ckpt.path, format!("not a gastereo training checkpoint ({what})"));
        let get = |k: &str| ckpt.meta.get(&format!("train.{k}")).cloned().ok_or_else(|| bad(k));
        let num = |k: &str| get(k)?.parse::<f64>().map_err(|_| bad(k));
        let crop = parse_size(&get("crop")?).map_err(|_| bad("crop"))?;
        let optimizer = match get("optimizer")?.as_str() {
            "adam" => Kind::ADAM,
            "sgd" => Kind::Sgd { momentum: num("momentum")? as f32 },
            _ => return Err(bad("optimizer")),
        };
        let drops = get("lr_drops")?;
        let drops = drops.split(',').filter(|d| !d.is_empty()).map(parse_drop).collect::<Result<Vec<_>>>()?;
        Ok(Settings {
            arch: ckpt.arch.ok_or_else(|| bad("arch"))?,
            max_disp: ckpt.max_disp.ok_or_else(|| bad("max_disp"))?,
            data: get("data")?,
            crop,
            batch: num("batch")? as usize,
            accumulate: num("accumulate")? as usize,
            optimizer,
            lr: Schedule { base: num("lr")? as f32, drops },
            seed: get("seed")?.parse().map_err(|_| bad("seed"))?,
            save_every: num("save_every")? as u64,
            // Checkpoints from before the option trained without it.
            augment: ckpt.meta.get("train.augment").is_some_and(|a| a == "true"),
            zoom: ckpt.meta.get("train.zoom").map_or(Ok(1.0), |_| num("zoom"))? as f32,
            mix: Mix {
                near: ckpt.meta.get("train.near").map_or(Ok(0.0), |_| num("near"))? as f32,
                perspective: ckpt.meta.get("train.perspective").map_or(Ok(0.0), |_| num("perspective"))? as f32,
                solid: ckpt.meta.get("train.solid").map_or(Ok(0.0), |_| num("solid"))? as f32,
                thin: ckpt.meta.get("train.thin").map_or(Ok(0.0), |_| num("thin"))? as f32,
                camera: ckpt.meta.get("train.camera").map_or(Ok(0.0), |_| num("camera"))? as f32,
            },
        })
    }
}

/// `STEP:FACTOR`, e.g. `400:0.1`: after STEP steps the rate is multiplied by FACTOR.
pub fn parse_drop(s: &str) -> Result<(u64, f32)> {
    let bad = || Error::Invalid(format!("{s:?} is not a learning-rate drop STEP:FACTOR (e.g. 400:0.1)"));
    let (step, factor) = s.split_once(':').ok_or_else(bad)?;
    Ok((step.trim().parse().map_err(|_| bad())?, factor.trim().parse().map_err(|_| bad())?))
}

/// A run's state after some steps.
#[derive(Clone, Debug)]
pub struct State {
    pub settings: Settings,
    pub weights: HashMap<String, Tensor>,
    pub optimizer: Optimizer,
    /// Metadata besides the settings that both files carry (what a run started from records of
    /// itself, as `gastereo adapt` keeps the starting model's).
    pub meta: BTreeMap<String, String>,
}

const BUFFER: &str = "optimizer.";

pub fn checkpoint_path(dir: &Path) -> PathBuf {
    dir.join("checkpoint.safetensors")
}

impl State {
    /// Writes the checkpoint and the model of this state into `dir`.
    pub fn save(&self, dir: &Path) -> Result<()> {
        let s = &self.settings;
        let weights: BTreeMap<String, Tensor> = self.weights.iter().map(|(k, v)| (k.clone(), v.clone())).collect();
        let mut meta = self.meta.clone();
        meta.extend(s.to_meta());
        meta.insert("train.step".into(), self.optimizer.step.to_string());
        // The settings go into the model too, so that exported weights say how they were made.
        let model = Checkpoint {
            path: dir.join("model.safetensors"),
            tensors: weights.clone(),
            arch: Some(s.arch),
            max_disp: Some(s.max_disp),
            meta: meta.clone(),
        };
        let mut tensors = weights;
        for (name, bufs) in &self.optimizer.buffers {
            for (k, b) in bufs.iter().enumerate() {
                tensors.insert(format!("{BUFFER}{k}.{name}"), b.clone());
            }
        }
        let ckpt =
            Checkpoint { path: checkpoint_path(dir), tensors, arch: Some(s.arch), max_disp: Some(s.max_disp), meta };
        atomically(&ckpt.path, |tmp| save_safetensors(tmp, &ckpt))?;
        atomically(&model.path, |tmp| save_safetensors(tmp, &model))
    }

    /// The state saved in `dir`.
    pub fn load(dir: &Path) -> Result<State> {
        let path = checkpoint_path(dir);
        if !path.exists() {
            return Err(Error::file(&path, "no checkpoint to resume from"));
        }
        let ckpt = load_safetensors(&path)?;
        let settings = Settings::from_meta(&ckpt)?;
        let step =
            ckpt.meta.get("train.step").and_then(|s| s.parse().ok()).ok_or_else(|| Error::file(&path, "no step"))?;
        let meta =
            ckpt.meta.iter().filter(|(k, _)| !k.starts_with("train.")).map(|(k, v)| (k.clone(), v.clone())).collect();
        let mut weights = HashMap::new();
        let mut buffers: HashMap<String, Vec<(usize, Tensor)>> = HashMap::new();
        for (name, t) in ckpt.tensors {
            match name.strip_prefix(BUFFER).and_then(|r| r.split_once('.')) {
                Some((k, param)) => buffers
                    .entry(param.to_string())
                    .or_default()
                    .push((k.parse().map_err(|_| Error::file(&path, format!("bad buffer {name}")))?, t)),
                None => {
                    weights.insert(name, t);
                }
            }
        }
        let buffers = buffers
            .into_iter()
            .map(|(n, mut b)| {
                b.sort_by_key(|(k, _)| *k);
                (n, b.into_iter().map(|(_, t)| t).collect())
            })
            .collect();
        let optimizer = Optimizer { kind: settings.optimizer, step, buffers };
        Ok(State { settings, weights, optimizer, meta })
    }
}
