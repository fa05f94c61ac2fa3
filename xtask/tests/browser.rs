//! The browser build in a real browser: the page built by `cargo xtask web`, served on 127.0.0.1,
//! runs the built-in model in headless Chromium (WebGPU on SwiftShader, Dawn compiling the WGSL
//! with Tint) on a small crop of the Aloe pair; its disparity must match the native CPU backend's
//! within 1e-3 px, and its confidence (asked for in the second run) within 1e-3 on all but 0.1 %
//! of the pixels (those whose disparity lies within a rounding of halfway between two planes).
//! With WebGPU off the page must say so. Needs Debian's `chromium` (CI installs it).

use gastereo_infer::{Device, Model, Options};
use gastereo_io::images::read_rgb;
use std::path::Path;
use std::time::Duration;
use xtask::{browser, page, server};

/// A 192×144 crop of the Aloe pair's half-resolution views (pixels unchanged).
fn crop_pair(dir: &Path) {
    std::fs::create_dir_all(dir).unwrap();
    for view in ["left", "right"] {
        let from = page::root().join(format!("assets/middlebury2006-aloe/half/{view}.png"));
        let img = image::open(&from).unwrap().crop_imm(200, 150, 192, 144);
        img.save(dir.join(format!("{view}.png"))).unwrap();
    }
}

#[test]
fn the_page_runs_the_builtin_model_in_chromium_as_the_native_backend_does() {
    let out = page::root().join("target/web-test");
    page::build(&out).unwrap();
    crop_pair(&out.join("pair"));
    let server = server::start(&out, 0).unwrap();

    let (left, right) = (read_rgb(&out.join("pair/left.png")).unwrap(), read_rgb(&out.join("pair/right.png")).unwrap());
    let mut native = Model::open(&Options { device: Device::Cpu, confidence: true, ..Options::default() }).unwrap();
    let expected = native.infer(&left, &right).unwrap();
    let sure = expected.confidence.as_ref().expect("the native confidence");

    // As the adapter allows, then with every tensor over 2 MiB split into windows (the cost
    // volume, 17 MB at this size, and the full-resolution features), one output window per
    // dispatch as WebGPU requires, and the confidence asked for.
    for limit in ["", "&max-binding=2097152&confidence"] {
        let query = format!("?report&left=pair/left.png&right=pair/right.png{limit}");
        let report = browser::drive(&server, &query, &browser::WEBGPU_FLAGS, Duration::from_secs(900)).unwrap();
        assert!(report.status.starts_with('{'), "the page failed ({query}): {}", report.status);
        println!("browser{limit}: {}", report.status);
        assert!(report.console.is_empty(), "the page's console: {:#?}", report.console);
        let web = report.disparity.expect("the page posted its disparity");
        let summary = format!("\"summary\":\"{}\"", expected.describe());
        assert!(report.status.contains(&summary), "native: {}", expected.describe());
        assert_eq!(web.len(), expected.disparity.data().len());
        let worst = web.iter().zip(expected.disparity.data()).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
        println!("largest difference from the native CPU backend: {worst:.2e} px");
        assert!(worst <= 1e-3, "the browser's disparity ({query}) is {worst} px from the native one");
        match report.confidence {
            Some(web) if limit.contains("confidence") => {
                assert_eq!(web.len(), sure.data().len());
                let diffs: Vec<f32> = web.iter().zip(sure.data()).map(|(a, b)| (a - b).abs()).collect();
                let worst = diffs.iter().copied().fold(0.0f32, f32::max);
                let off = diffs.iter().filter(|&&d| d > 1e-3).count();
                println!("confidence: largest difference {worst:.2e}, {off} of {} pixels past 1e-3", diffs.len());
                // A disparity within a rounding of halfway between two planes centres its window on
                // either: those few pixels' mass may differ by a plane's share.
                assert!(off * 1000 <= diffs.len(), "{off} pixels' confidence is more than 1e-3 from the native one");
            }
            None if !limit.contains("confidence") => {}
            got => panic!("confidence {} with {query:?}", if got.is_some() { "posted" } else { "missing" }),
        }
    }

    let report = browser::drive(&server, "?report", &browser::NO_WEBGPU_FLAGS, Duration::from_secs(120)).unwrap();
    assert!(report.status.starts_with("no-webgpu: This browser offers no WebGPU"), "{}", report.status);
    assert!(report.disparity.is_none());
    // The console is read (so that its emptiness above means something): Chromium says why.
    assert!(report.console.iter().any(|l| l.contains("No available adapters")), "{:#?}", report.console);
}
