//! Every compute entry point of every shader, as the GPU backend builds it (each value of its
//! `override` constants, the subgroup module with the subgroup capability), translated by naga to
//! what the other wgpu backends hand their drivers: SPIR-V (Vulkan), MSL (Metal), HLSL (DX12) and
//! GLSL ES 3.10 (OpenGL ES). A Metal or DX12 user should not be the first to meet a shader that
//! validates as WGSL but does not translate. An error names the file, the entry point, the
//! overrides and the language.

use naga::back::pipeline_constants::process_overrides;
use naga::back::PipelineConstants;
use naga::back::{glsl, hlsl, msl, spv};
use naga::valid::{Capabilities, ModuleInfo, ValidationFlags, Validator};
use naga::{Module, ShaderStage};
use std::path::Path;

/// A shader as the backend compiles it: its name, source and the capability it needs.
struct Source {
    name: String,
    wgsl: String,
    subgroups: bool,
}

fn sources() -> Vec<Source> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("shaders");
    let read = |p: &Path| std::fs::read_to_string(p).unwrap();
    let mut out: Vec<Source> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "wgsl"))
        .map(|p| Source { name: p.file_name().unwrap().to_string_lossy().into(), wgsl: read(&p), subgroups: false })
        .collect();
    for entry in std::fs::read_dir(dir.join("subgroups")).unwrap() {
        let p = entry.unwrap().path();
        let base = read(&dir.join(p.file_name().unwrap()));
        let name = format!("subgroups/{}", p.file_name().unwrap().to_string_lossy());
        out.push(Source { name, wgsl: format!("{base}{}", read(&p)), subgroups: true });
    }
    out.sort_by(|a, b| a.name.cmp(&b.name));
    out
}

/// Every assignment of the module's `override` constants the backend uses: `OB`, the register
/// block of the convolutions, is 1 to 8 (`gastereo_gpu::conv`); no other shader has overrides.
fn override_values(module: &Module) -> Vec<PipelineConstants> {
    let names: Vec<String> = module.overrides.iter().filter_map(|(_, o)| o.name.clone()).collect();
    match names.as_slice() {
        [] => vec![PipelineConstants::default()],
        [ob] if ob == "OB" => (1..=8).map(|v| [(ob.clone(), v as f64)].into_iter().collect()).collect(),
        other => panic!("overrides {other:?}: say here which values the backend gives them"),
    }
}

/// The four translations of `entry` of a module whose overrides are resolved; the errors, named.
fn translate(module: &Module, info: &ModuleInfo, entry: &str, subgroups: bool) -> Vec<(&'static str, String)> {
    let mut errors = Vec::new();
    let spv_pipeline = spv::PipelineOptions { shader_stage: ShaderStage::Compute, entry_point: entry.into() };
    let spv_options = spv::Options { lang_version: (1, 3), ..Default::default() };
    if let Err(e) = spv::write_vec(module, info, &spv_options, Some(&spv_pipeline)) {
        errors.push(("SPIR-V", e.to_string()));
    }
    let msl_options = msl::Options { lang_version: (2, 1), ..Default::default() };
    let msl_pipeline =
        msl::PipelineOptions { entry_point: Some((ShaderStage::Compute, entry.into())), ..Default::default() };
    if let Err(e) = msl::write_string(module, info, &msl_options, &msl_pipeline) {
        errors.push(("MSL", e.to_string()));
    }
    let hlsl_options = hlsl::Options { shader_model: hlsl::ShaderModel::V6_0, ..Default::default() };
    let hlsl_pipeline = hlsl::PipelineOptions { entry_point: Some((ShaderStage::Compute, entry.into())) };
    let mut text = String::new();
    if let Err(e) = hlsl::Writer::new(&mut text, &hlsl_options, &hlsl_pipeline).write(module, info, None) {
        errors.push(("HLSL", e.to_string()));
    }
    // wgpu's OpenGL backend offers no subgroups: their module is never built there.
    if !subgroups {
        let glsl_options = glsl::Options { version: glsl::Version::new_gles(310), ..Default::default() };
        let glsl_pipeline =
            glsl::PipelineOptions { shader_stage: ShaderStage::Compute, entry_point: entry.into(), multiview: None };
        let mut text = String::new();
        let written = glsl::Writer::new(&mut text, module, info, &glsl_options, &glsl_pipeline, Default::default())
            .and_then(|mut w| w.write());
        if let Err(e) = written {
            errors.push(("GLSL ES 3.10", e.to_string()));
        }
    }
    errors
}

#[test]
fn every_shader_translates_to_spirv_msl_hlsl_and_glsl() {
    let (mut failures, mut count) = (Vec::new(), 0);
    for source in sources() {
        let module = naga::front::wgsl::parse_str(&source.wgsl).unwrap_or_else(|e| panic!("{}: {e}", source.name));
        let caps = if source.subgroups { Capabilities::SUBGROUP } else { Capabilities::empty() };
        let info = Validator::new(ValidationFlags::all(), caps).validate(&module).expect("tests/shaders.rs validates");
        let entries: Vec<String> = module.entry_points.iter().map(|e| e.name.clone()).collect();
        for entry in &entries {
            for constants in override_values(&module) {
                let stage = Some((ShaderStage::Compute, entry.as_str()));
                let (m, i) = process_overrides(&module, &info, stage, &constants)
                    .unwrap_or_else(|e| panic!("{} {entry} {constants:?}: {e}", source.name));
                for (language, e) in translate(&m, &i, entry, source.subgroups) {
                    failures.push(format!("{} {entry} {constants:?} to {language}: {e}", source.name));
                }
                count += 1;
            }
        }
    }
    println!("TRANSLATION {count} entry points and override values to SPIR-V, MSL, HLSL and GLSL");
    assert!(count > 40, "only {count} entry points found");
    assert!(failures.is_empty(), "{} translation(s) failed:\n{}", failures.len(), failures.join("\n"));
}
