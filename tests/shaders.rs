//! Every file in `shaders/` parses and validates with naga, the WGSL front end wgpu uses; an error
//! names the file and the line.

use std::path::Path;

#[test]
fn shaders_validate_with_naga() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("shaders");
    let mut files: Vec<_> = std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().path()).collect();
    files.retain(|p| p.extension().is_some_and(|e| e == "wgsl"));
    files.sort();
    assert!(!files.is_empty(), "no shaders in {dir:?}");
    let mut failures = Vec::new();
    for path in &files {
        let source = std::fs::read_to_string(path).unwrap();
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        let module = match naga::front::wgsl::parse_str(&source) {
            Ok(m) => m,
            Err(e) => {
                failures.push(e.emit_to_string_with_path(&source, &name));
                continue;
            }
        };
        let mut validator =
            naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::empty());
        if let Err(e) = validator.validate(&module) {
            failures.push(e.emit_to_string_with_path(&source, &name));
        }
        println!("validated {name}");
    }
    // The subgroup kernels, as the GPU backend builds them: after the file of their op, validated
    // with the subgroup capability.
    for entry in std::fs::read_dir(dir.join("subgroups")).unwrap() {
        let path = entry.unwrap().path();
        let name = format!("subgroups/{}", path.file_name().unwrap().to_string_lossy());
        let base = std::fs::read_to_string(dir.join(path.file_name().unwrap())).unwrap();
        let source = format!("{base}{}", std::fs::read_to_string(&path).unwrap());
        let caps = naga::valid::Capabilities::SUBGROUP;
        let checked = naga::front::wgsl::parse_str(&source)
            .map_err(|e| e.emit_to_string_with_path(&source, &name))
            .and_then(|m| {
                let mut v = naga::valid::Validator::new(naga::valid::ValidationFlags::all(), caps);
                v.validate(&m).map(drop).map_err(|e| e.emit_to_string_with_path(&source, &name))
            });
        match checked {
            Ok(()) => println!("validated {name}"),
            Err(e) => failures.push(e),
        }
    }
    assert!(failures.is_empty(), "{} shader(s) failed:\n{}", failures.len(), failures.join("\n"));
}

/// One name per op family: `shaders/<op>.wgsl`, `gastereo-gpu/src/<op>.rs`, `gastereo-ref/src/<op>.rs`
/// and `tests/ops/<op>.rs` all exist together.
#[test]
fn every_shader_has_its_reference_gpu_module_and_tests() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut names: Vec<String> = std::fs::read_dir(root.join("shaders"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "wgsl"))
        .filter_map(|p| p.file_stem().map(|s| s.to_string_lossy().into_owned()))
        .collect();
    names.sort();
    for name in &names {
        for place in ["crates/gastereo-gpu/src", "crates/gastereo-ref/src", "tests/ops"] {
            let file = root.join(place).join(format!("{name}.rs"));
            assert!(file.exists(), "shaders/{name}.wgsl has no {}", file.display());
        }
    }
    assert_eq!(names.len(), 16, "op families (with matmul, the ceiling of `gastereo bench`): {names:?}");
}
