//! `gastereo convert` on checkpoints written by PyTorch in both container formats (zip, and the
//! legacy pickle stream of the released GA-Net files): the tensors come out exactly as PyTorch
//! holds them, and the converted weights run.

use gastereo_core::Tensor;
use gastereo_models::weights::{load_pth, load_safetensors};
use safetensors::SafeTensors;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures").join(name)
}

/// The weights rebuilt from the shared storages and each view's shape, strides and offset.
fn expected() -> BTreeMap<String, Tensor<f32>> {
    let bytes = std::fs::read(fixture("ganet11_views.safetensors")).unwrap();
    let (_, header) = SafeTensors::read_metadata(&bytes).unwrap();
    let st = SafeTensors::deserialize(&bytes).unwrap();
    let base = |name: &str| -> Vec<f32> {
        st.tensor(name).unwrap().data().chunks_exact(4).map(|b| f32::from_le_bytes(b.try_into().unwrap())).collect()
    };
    let (signed, positive) = (base("signed"), base("positive"));
    let mut out = BTreeMap::new();
    for (name, view) in header.metadata().as_ref().unwrap() {
        let v: serde_json::Value = serde_json::from_str(view).unwrap();
        let list = |key: &str| -> Vec<usize> {
            v[key].as_array().unwrap().iter().map(|x| x.as_u64().unwrap() as usize).collect()
        };
        let (shape, strides, offset) = (list("shape"), list("strides"), v["offset"].as_u64().unwrap() as usize);
        let src = if v["base"] == "positive" { &positive } else { &signed };
        let count: usize = shape.iter().product();
        let mut data = Vec::with_capacity(count);
        for flat in 0..count {
            let (mut rest, mut at) = (flat, offset);
            for d in (0..shape.len()).rev() {
                at += (rest % shape[d]) * strides[d];
                rest /= shape[d];
            }
            data.push(src[at]);
        }
        out.insert(name.clone(), Tensor::from_vec(&shape, data));
    }
    out
}

#[test]
fn convert_reads_zip_and_legacy_checkpoints_exactly() {
    let want = expected();
    assert_eq!(want.len(), 303);
    for file in ["ganet11_zip.pth", "ganet11_legacy.pth"] {
        let got = load_pth(&fixture(file)).unwrap();
        // The training-only disp0 head is read too; `bind` ignores it for inference.
        assert!(got.tensors.contains_key("cost_agg.disp0.conv32x1.weight"), "{file}");
        for (name, t) in &want {
            assert_eq!(got.tensors.get(name), Some(t), "{file}: {name}");
        }
        assert_eq!(got.tensors.len(), want.len() + 1, "{file}: num_batches_tracked dropped, module. stripped");
    }
}

#[test]
fn convert_cli_writes_safetensors_that_run_like_their_twin() {
    let dir = std::env::temp_dir().join(format!("gastereo-convert-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let want = expected();
    let twin = dir.join("twin.safetensors");
    let ckpt = gastereo_models::weights::Checkpoint {
        path: twin.clone(),
        tensors: want.clone(),
        arch: Some(gastereo_models::Arch::Ganet11),
        max_disp: Some(12),
        meta: Default::default(),
    };
    gastereo_models::weights::save_safetensors(&twin, &ckpt).unwrap();
    let left = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/middlebury2006-aloe/left.jpg");
    let right = left.with_file_name("right.jpg");
    let mut outputs = Vec::new();
    for (i, file) in ["ganet11_zip.pth", "ganet11_legacy.pth"].iter().enumerate() {
        let converted = dir.join(format!("converted{i}.safetensors"));
        let bin = env!("CARGO_BIN_EXE_gastereo");
        let o = Command::new(bin)
            .args(["convert", fixture(file).to_str().unwrap(), "-o", converted.to_str().unwrap()])
            .args(["--max-disp", "12"])
            // The zip checkpoint names its architecture, the legacy one leaves it to be recognised.
            .args(if i == 0 { &["--arch", "ganet11"][..] } else { &[] })
            .output()
            .unwrap();
        assert!(o.status.success(), "{file}: {}", String::from_utf8_lossy(&o.stderr));
        let loaded = load_safetensors(&converted).unwrap();
        assert_eq!(loaded.arch, Some(gastereo_models::Arch::Ganet11));
        assert_eq!(loaded.max_disp, Some(12));
        for (name, t) in &want {
            assert_eq!(loaded.tensors.get(name), Some(t), "{file} converted: {name}");
        }
        outputs.push(converted);
    }
    // Run the converted weights and the twin on a crop-sized problem (the full Aloe pair, downscaled).
    let small = |p: &Path, name: &str| {
        let img = image::open(p).unwrap().resize_exact(96, 83, image::imageops::FilterType::Triangle).to_rgb8();
        let out = dir.join(name);
        img.save(&out).unwrap();
        out
    };
    let (l, r) = (small(&left, "l.png"), small(&right, "r.png"));
    let run = |model: &Path, out: &str| {
        let out = dir.join(out);
        let o = Command::new(env!("CARGO_BIN_EXE_gastereo"))
            .args(["infer", l.to_str().unwrap(), r.to_str().unwrap(), "-o", out.to_str().unwrap()])
            .args(["--model", model.to_str().unwrap()])
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        std::fs::read(out).unwrap()
    };
    let twin_out = run(&twin, "twin.npy");
    assert_eq!(run(&outputs[0], "zip.npy"), twin_out, "zip checkpoint vs twin");
    assert_eq!(run(&outputs[1], "legacy.npy"), twin_out, "legacy checkpoint vs twin");
}
