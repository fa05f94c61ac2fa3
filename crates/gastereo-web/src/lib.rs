//! The inference library in the browser: the built-in model (or any weights) on the page's WebGPU
//! adapter through wgpu, images decoded as the command decodes them, the disparity back as values,
//! colours and the bytes of a PFM or 16-bit PNG file. `www/` is the page; `cargo xtask web` builds
//! it and serves it on 127.0.0.1.
//!
//! Everything that waits for the GPU is a promise: a browser answers through its event loop, so
//! nothing here blocks (see [`gastereo_core::Executor::run_async`]).

use gastereo_core::{Error, Tensor};
use gastereo_gpu::{Gpu, GpuExecutor, GpuOptions};
use gastereo_infer::{Model, Options};
use gastereo_io::colormap::{self, paint, Colormap, Span};
use gastereo_io::disparity::{encode, encode_confidence, Format};
use gastereo_io::images::decode_rgb;
use gastereo_models::weights::parse_safetensors;
use std::cell::{Cell, RefCell};
use std::path::Path;
use std::rc::Rc;
use wasm_bindgen::prelude::*;

fn js(e: Error) -> JsError {
    JsError::new(&e.to_string())
}

/// A model on the browser's GPU (the page names the adapter: the browser tells scripts more of
/// it than wgpu).
#[wasm_bindgen]
pub struct Stereo {
    /// Taken out while a pair runs, so that a second call meanwhile is told so.
    model: Rc<RefCell<Option<Model>>>,
    description: String,
    /// Whether the next pairs' maps come with their confidence.
    confident: Rc<Cell<bool>>,
}

#[wasm_bindgen]
impl Stereo {
    /// Opens the browser's WebGPU adapter and puts `weights` (a safetensors file's bytes, such as
    /// the built-in model's; `name` says what they are, followed by the name their metadata
    /// records, if any) on it, with the settings the weights record. `max_binding_bytes`
    /// (optional) binds at most that much of a tensor at once, below the adapter's limit: tensors
    /// larger than it are split as on a device whose limit it is.
    pub async fn open(weights: Vec<u8>, name: String, max_binding_bytes: Option<f64>) -> Result<Stereo, JsError> {
        console_error_panic_hook::set_once();
        let ckpt = parse_safetensors(&weights, Path::new(&name)).map_err(js)?;
        let options = GpuOptions { max_binding_bytes: max_binding_bytes.map(|b| b as u64), ..GpuOptions::default() };
        let gpu = Gpu::new_async(&options).await.map_err(js)?;
        let executor = Box::new(GpuExecutor::new(gpu));
        // Weights that carry their name (the built-in model's do) are shown by it.
        let name = match ckpt.meta.get("name") {
            Some(own) => format!("{name} {own}"),
            None => name,
        };
        let model = Model::on(ckpt, name, &Options::default(), executor, None).map_err(js)?;
        let description = format!("{} ({}, {})", model.name, model.arch, model.settings);
        Ok(Stereo { model: Rc::new(RefCell::new(Some(model))), description, confident: Rc::new(Cell::new(false)) })
    }

    /// Whether each map comes with its confidence (`infer --confidence`: the share of the model's
    /// probability within ±2 planes of the disparity, in [0, 1]); off by default.
    #[wasm_bindgen(getter)]
    pub fn confidence(&self) -> bool {
        self.confident.get()
    }

    #[wasm_bindgen(setter)]
    pub fn set_confidence(&self, on: bool) {
        self.confident.set(on);
    }

    /// The model's name and settings.
    #[wasm_bindgen(getter)]
    pub fn model(&self) -> String {
        self.description.clone()
    }

    /// The disparity of the left image against the right one (the bytes of two PNG or JPEG files
    /// of one size): a promise of a [`Disparity`].
    pub fn infer(&self, left: Vec<u8>, right: Vec<u8>) -> js_sys::Promise {
        let model = self.model.clone();
        let confident = self.confident.get();
        wasm_bindgen_futures::future_to_promise(async move {
            let left = decode_rgb("left image", &left).map_err(js)?;
            let right = decode_rgb("right image", &right).map_err(js)?;
            let mut running = model.take().ok_or_else(|| JsError::new("the model is still running a pair"))?;
            running.engine.set_confidence(confident);
            let inferred = running.infer_async(&left, &right).await;
            model.replace(Some(running));
            let inferred = inferred.map_err(js)?;
            let summary = inferred.describe();
            Ok(Disparity { map: inferred.disparity, confidence: inferred.confidence, summary }.into())
        })
    }
}

/// A disparity map (the left view's, in pixels of the pair) and how it was made.
#[wasm_bindgen]
pub struct Disparity {
    map: Tensor<f32>,
    confidence: Option<Tensor<f32>>,
    summary: String,
}

#[wasm_bindgen]
impl Disparity {
    #[wasm_bindgen(getter)]
    pub fn width(&self) -> usize {
        self.map.dim(1)
    }

    #[wasm_bindgen(getter)]
    pub fn height(&self) -> usize {
        self.map.dim(0)
    }

    /// "range found 0–82 px (…), run at 1.75× (192 there)".
    #[wasm_bindgen(getter)]
    pub fn summary(&self) -> String {
        self.summary.clone()
    }

    /// The disparities, row by row.
    pub fn values(&self) -> Vec<f32> {
        self.map.data().to_vec()
    }

    /// The top of the colour scale: the largest disparity.
    #[wasm_bindgen(getter)]
    pub fn top(&self) -> f32 {
        colormap::top(None, &self.map)
    }

    /// The map in the KITTI colours as RGBA bytes, for a canvas.
    pub fn rgba(&self) -> Vec<u8> {
        let rgb = colormap::colorize(&self.map, self.top());
        rgb.chunks(3).flat_map(|p| [p[0], p[1], p[2], 255]).collect()
    }

    /// The bytes of a PFM file of the map.
    pub fn pfm(&self) -> Result<Vec<u8>, JsError> {
        encode(Format::Pfm, &self.map).map_err(js)
    }

    /// The bytes of a 16-bit PNG of the map (KITTI's d·256).
    pub fn png16(&self) -> Result<Vec<u8>, JsError> {
        encode(Format::Png, &self.map).map_err(js)
    }

    /// Whether the map came with its confidence ([`Stereo::set_confidence`]).
    #[wasm_bindgen(getter, js_name = hasConfidence)]
    pub fn has_confidence(&self) -> bool {
        self.confidence.is_some()
    }

    /// The confidence, row by row (empty without one).
    #[wasm_bindgen(js_name = confidenceValues)]
    pub fn confidence_values(&self) -> Vec<f32> {
        self.confidence.as_ref().map(|c| c.data().to_vec()).unwrap_or_default()
    }

    /// The confidence in magma from 0 (black) to 1 as RGBA bytes, for a canvas (empty without one).
    #[wasm_bindgen(js_name = confidenceRgba)]
    pub fn confidence_rgba(&self) -> Vec<u8> {
        let Some(c) = &self.confidence else { return Vec::new() };
        let rgb = paint(c, Colormap::Magma, Span { lo: 0.0, hi: 1.0 });
        rgb.chunks(3).flat_map(|p| [p[0], p[1], p[2], 255]).collect()
    }

    /// The bytes of a PFM file of the confidence.
    #[wasm_bindgen(js_name = confidencePfm)]
    pub fn confidence_pfm(&self) -> Result<Vec<u8>, JsError> {
        encode_confidence(Format::Pfm, self.confident_map()?).map_err(js)
    }

    /// The bytes of a 16-bit PNG of the confidence (c·65535).
    #[wasm_bindgen(js_name = confidencePng16)]
    pub fn confidence_png16(&self) -> Result<Vec<u8>, JsError> {
        encode_confidence(Format::Png, self.confident_map()?).map_err(js)
    }
}

impl Disparity {
    fn confident_map(&self) -> Result<&Tensor<f32>, JsError> {
        self.confidence.as_ref().ok_or_else(|| JsError::new("this map was made without its confidence"))
    }
}
