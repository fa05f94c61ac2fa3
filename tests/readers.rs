//! Disparity readers: round trips of every format, dataset layouts found, and a seeded mutation
//! test: truncated files, flipped bytes and absurd header sizes are errors, never panics or
//! allocations of what a header merely claims. `GASTEREO_MUTATIONS=N` runs N per format (the suite
//! runs 2000).

use gastereo_core::{SeededRng, Tensor};
use gastereo_io::disparity;
use std::path::{Path, PathBuf};

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("gastereo-readers-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A 5 × 7 map of disparities on the 1/256 grid of 16-bit PNG (whose writer keeps 0 for unknown
/// pixels and writes a disparity 0 as 1/256).
fn map() -> Tensor<f32> {
    let mut rng = SeededRng::new(3);
    let mut t = rng.uniform(&[5, 7], 0.5, 200.0);
    t.data_mut().iter_mut().for_each(|v| *v = (*v * 256.0).round() / 256.0);
    t
}

#[test]
fn disparity_formats_round_trip() {
    let dir = scratch("round");
    let want = map();
    for ext in ["pfm", "png", "npy", "exr"] {
        let path = dir.join(format!("d.{ext}"));
        disparity::write(&path, &want).unwrap();
        let got = disparity::read(&path).unwrap();
        assert_eq!(got, want, "{ext} round trip");
    }
    let _ = std::fs::remove_dir_all(dir);
}

/// The bytes the browser offers for download are the files the command writes, for disparities
/// and confidences alike (16-bit PNG: d·256 and c·65535).
#[test]
fn encoded_bytes_are_the_written_files() {
    let dir = scratch("encoded");
    let disp = map();
    let mut conf = SeededRng::new(4).uniform(&[5, 7], 0.0, 1.0);
    conf.data_mut()[3] = f32::NAN;
    for format in [disparity::Format::Pfm, disparity::Format::Png, disparity::Format::Npy] {
        let ext = format!("{format:?}").to_lowercase();
        let (d, c) = (dir.join(format!("d.{ext}")), dir.join(format!("c.{ext}")));
        disparity::write(&d, &disp).unwrap();
        disparity::write_confidence(&c, &conf).unwrap();
        assert_eq!(disparity::encode(format, &disp).unwrap(), std::fs::read(&d).unwrap(), "{ext} disparity");
        assert_eq!(
            disparity::encode_confidence(format, &conf).unwrap(),
            std::fs::read(&c).unwrap(),
            "{ext} confidence"
        );
    }
    let png = image::load_from_memory(&disparity::encode_confidence(disparity::Format::Png, &conf).unwrap()).unwrap();
    let values = png.into_luma16().into_raw();
    assert_eq!(values[3], 0, "no confidence is 0");
    assert_eq!(values[0], (conf.data()[0] * 65535.0).round() as u16);
    let _ = std::fs::remove_dir_all(dir);
}

fn touch_pair(left: &Path, right: &Path, disp: &Path, disp_value: &Tensor<f32>) {
    for p in [left, right] {
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        image::RgbImage::new(7, 5).save(p).unwrap();
    }
    std::fs::create_dir_all(disp.parent().unwrap()).unwrap();
    disparity::write(disp, disp_value).unwrap();
}

#[test]
fn dataset_layouts_are_found() {
    use gastereo_data::layouts::open_folder;
    use gastereo_data::Dataset;
    let d = map();
    let kitti = scratch("kitti15");
    for n in ["000000_10.png", "000001_10.png"] {
        touch_pair(
            &kitti.join("image_2").join(n),
            &kitti.join("image_3").join(n),
            &kitti.join("disp_occ_0").join(n),
            &d,
        );
    }
    let k2012 = scratch("kitti12");
    touch_pair(
        &k2012.join("colored_0/000000_10.png"),
        &k2012.join("colored_1/000000_10.png"),
        &k2012.join("disp_occ/000000_10.png"),
        &d,
    );
    let sf = scratch("sceneflow");
    touch_pair(
        &sf.join("frames_finalpass/TRAIN/A/0000/left/0006.png"),
        &sf.join("frames_finalpass/TRAIN/A/0000/right/0006.png"),
        &sf.join("disparity/TRAIN/A/0000/left/0006.pfm"),
        &d,
    );
    let mb = scratch("middlebury");
    touch_pair(&mb.join("Adirondack/im0.png"), &mb.join("Adirondack/im1.png"), &mb.join("Adirondack/disp0GT.pfm"), &d);
    for (dir, layout, pairs) in
        [(&kitti, "KITTI 2015", 2), (&k2012, "KITTI 2012", 1), (&sf, "SceneFlow", 1), (&mb, "Middlebury 2014", 1)]
    {
        let list = open_folder(dir, None).unwrap();
        assert!(list.describe().contains(layout), "{}", list.describe());
        assert_eq!(list.pairs(), Some(pairs));
        let s = list.get(0).unwrap();
        assert_eq!((s.height, s.width), (5, 7));
        assert_eq!(s.disp, d.data(), "{layout}: the ground truth read back");
    }
    let empty = scratch("empty");
    let err = open_folder(&empty, None).err().expect("an empty folder is an error").to_string();
    assert!(err.contains("no known dataset layout"), "{err}");
    for dir in [kitti, k2012, sf, mb, empty] {
        let _ = std::fs::remove_dir_all(dir);
    }
}

/// An EXR whose mutated header claims 140 TB of samples: the exr crate aborted the process
/// allocating them (found by the long mutation run).
#[test]
fn an_exr_claiming_terabytes_is_an_error() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/claims_140tb.exr");
    let err = disparity::read(&path).unwrap_err().to_string();
    assert!(err.contains("claims") && err.contains("more than the file can hold"), "{err}");
    println!("{err}");
}

/// A `.pth` of 1.6 KB whose one tensor views a single float with strides of 0 as 40000 × 40000:
/// reading it took 12.5 GB and a minute before the reader bounded what the tensors may take.
#[test]
fn a_pth_claiming_gigabytes_is_refused_before_reading() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/claims_6gb.pth");
    let err = gastereo_models::weights::load_pth(&path).unwrap_err().to_string();
    assert!(err.contains("6400000000 bytes, more than a file of"), "{err}");
    println!("{err}");
}

/// `bytes` mutated: truncated, bytes flipped, or a header number made absurd.
fn mutate(bytes: &[u8], rng: &mut SeededRng) -> Vec<u8> {
    let mut b = bytes.to_vec();
    match rng.usize(0..=2) {
        0 => b.truncate(rng.usize(0..=bytes.len())),
        1 => {
            for _ in 0..rng.usize(1..=4) {
                let i = rng.usize(0..=b.len() - 1);
                b[i] ^= 1 << rng.usize(0..=7);
            }
        }
        _ => {
            // The first run of ASCII digits (PFM and NPY sizes) or some header bytes set high.
            let head = b.len().min(64);
            match b[..head].iter().position(u8::is_ascii_digit) {
                Some(i) if rng.chance(0.5) => {
                    let end = (i..head).find(|&j| !b[j].is_ascii_digit()).unwrap_or(head);
                    b.splice(i..end, b"4000000000".iter().copied());
                }
                _ => {
                    let i = rng.usize(0..=head - 1);
                    b[i] = 0xFF;
                }
            }
        }
    }
    b
}

#[test]
fn mutated_files_are_errors_not_panics() {
    let count: usize = std::env::var("GASTEREO_MUTATIONS").ok().and_then(|v| v.parse().ok()).unwrap_or(2000);
    let dir = scratch("mutations");
    let mut rng = SeededRng::new(17);
    let st = dir.join("w.safetensors");
    let ckpt = gastereo_models::weights::Checkpoint {
        path: st.clone(),
        tensors: [("a.weight".to_string(), map())].into_iter().collect(),
        arch: Some(gastereo_models::Arch::Ganet1),
        max_disp: Some(16),
        meta: Default::default(),
    };
    gastereo_models::weights::save_safetensors(&st, &ckpt).unwrap();
    let mut originals = vec![("safetensors", std::fs::read(&st).unwrap())];
    for ext in ["pfm", "png", "npy", "exr"] {
        let p = dir.join(format!("d.{ext}"));
        disparity::write(&p, &map()).unwrap();
        originals.push((ext, std::fs::read(&p).unwrap()));
    }
    std::panic::set_hook(Box::new(|_| {}));
    for (ext, bytes) in &originals {
        let path = dir.join(format!("m.{ext}"));
        let (mut errors, mut read) = (0, 0);
        for _ in 0..count {
            std::fs::write(&path, mutate(bytes, &mut rng)).unwrap();
            let outcome = std::panic::catch_unwind(|| match *ext {
                "safetensors" => gastereo_models::weights::load_safetensors(&path).map(|c| c.tensors.len()),
                _ => disparity::read(&path).map(|t| t.numel()),
            });
            match outcome {
                Ok(Ok(_)) => read += 1,
                Ok(Err(_)) => errors += 1,
                Err(_) => {
                    let _ = std::panic::take_hook();
                    panic!("{ext}: a mutated file panicked the reader (kept as {})", path.display());
                }
            }
        }
        println!("MUTATIONS {ext}: {count} files, {errors} errors, {read} read (mutations that kept the file valid)");
    }
    let _ = std::panic::take_hook();
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn pixels_in_memory_are_read_as_their_png_file() {
    use gastereo_io::images::{read_rgb, Pixels, RgbImage};
    let (w, h) = (7, 5);
    let mut rng = SeededRng::new(3);
    let rgba: Vec<u8> = rng.uniform(&[w * h * 4], 0.0, 255.0).data().iter().map(|&v| v as u8).collect();
    let gray: Vec<u16> = rng.uniform(&[w * h], 0.0, 65535.0).data().iter().map(|&v| v as u16).collect();
    let dir = scratch("pixels");
    let (rgba_png, gray_png) = (dir.join("rgba.png"), dir.join("gray16.png"));
    image::RgbaImage::from_raw(w as u32, h as u32, rgba.clone()).unwrap().save(&rgba_png).unwrap();
    let gray_img: image::ImageBuffer<image::Luma<u16>, Vec<u16>> =
        image::ImageBuffer::from_raw(w as u32, h as u32, gray.clone()).unwrap();
    gray_img.save(&gray_png).unwrap();
    let from_u8 = RgbImage::from_pixels("left", w, h, 4, Pixels::U8(rgba.clone())).unwrap();
    assert_eq!(from_u8, read_rgb(&rgba_png).unwrap());
    assert_eq!(RgbImage::from_pixels("left", w, h, 1, Pixels::U16(gray)).unwrap(), read_rgb(&gray_png).unwrap());
    // Floats of v / 255 are the 8-bit pixels exactly, alpha dropped.
    let floats: Vec<f32> = rgba.iter().map(|&v| v as f32 / 255.0).collect();
    assert_eq!(RgbImage::from_pixels("left", w, h, 4, Pixels::F32(floats)).unwrap(), from_u8);
    let fail = |channels, pixels| RgbImage::from_pixels("right", w, h, channels, pixels).unwrap_err().to_string();
    assert_eq!(fail(3, Pixels::U8(vec![0; 10])), "right: 10 values are not 5×7×3 pixels of 1 to 4 channels");
    assert_eq!(fail(5, Pixels::U8(vec![0; w * h * 5])), "right: 175 values are not 5×7×5 pixels of 1 to 4 channels");
    assert_eq!(fail(1, Pixels::F32(vec![1.5; w * h])), "right: the value 1.5 is outside [0, 1]");
    let empty = RgbImage::from_pixels("left", 0, h, 3, Pixels::U8(vec![])).unwrap_err().to_string();
    assert_eq!(empty, "left: an image of 0×5 pixels is empty");
}

#[path = "../fuzz/readers.rs"]
mod fuzz_readers;

/// Every file of the fuzz targets' committed corpora (`fuzz/corpus/<target>/`: the seeds, and each
/// input that once made a reader fail) through the reader its target fuzzes: the inputs that
/// libFuzzer found stay checked by the ordinary suite, on stable, in CI.
#[test]
fn fuzz_corpora_are_read_or_refused_without_panics() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/corpus");
    let mut targets = 0;
    for dir in std::fs::read_dir(&root).unwrap() {
        let dir = dir.unwrap().path();
        let target = dir.file_name().unwrap().to_str().unwrap().to_string();
        let mut files = 0;
        for file in std::fs::read_dir(&dir).unwrap() {
            let file = file.unwrap().path();
            let bytes = std::fs::read(&file).unwrap();
            let outcome = std::panic::catch_unwind(|| fuzz_readers::read(&target, &bytes));
            assert!(outcome.is_ok(), "{target}: {} panicked its reader", file.display());
            files += 1;
        }
        assert!(files > 0, "{target}: an empty corpus");
        targets += 1;
    }
    assert_eq!(targets, 9, "a corpus folder for each fuzz target");
}
