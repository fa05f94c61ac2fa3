//! Disparity maps (H × W, f32) to and from files, the format chosen by the extension:
//! `.exr` (one f32 channel "Y"), `.pfm` (rows bottom to top, little-endian), `.png` (16-bit, KITTI's
//! d·256 rounded, at least 1; 0 = invalid) and `.npy` (float32, C order); confidence maps alike
//! (16-bit PNG: c·65535).

use gastereo_core::{Error, Result, Tensor};
use std::path::Path;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    Exr,
    Pfm,
    Png,
    Npy,
}

impl Format {
    pub fn of(path: &Path) -> Result<Format> {
        match path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).as_deref() {
            Some("exr") => Ok(Format::Exr),
            Some("pfm") => Ok(Format::Pfm),
            Some("png") => Ok(Format::Png),
            Some("npy") => Ok(Format::Npy),
            _ => Err(Error::file(path, "unknown disparity format: use .exr, .pfm, .png or .npy")),
        }
    }
}

fn dims(d: &Tensor<f32>) -> (usize, usize) {
    match *d.shape() {
        [h, w] => (h, w),
        _ => panic!("a disparity map is H × W, got {:?}", d.shape()),
    }
}

/// Writes `disp` (H × W), whole or not at all.
pub fn write(path: &Path, disp: &Tensor<f32>) -> Result<()> {
    write_with(path, disp, "disparity", to_png16)
}

/// Writes a confidence map (H × W, in [0, 1]) as [`write`] writes a disparity, except in 16-bit
/// PNG: c·65535 rounded.
pub fn write_confidence(path: &Path, conf: &Tensor<f32>) -> Result<()> {
    write_with(path, conf, "confidence", confidence_png16)
}

/// A confidence's 16-bit PNG value: c·65535 rounded, 0 where there is none.
fn confidence_png16(c: f32) -> u16 {
    if c.is_finite() {
        (c * 65535.0).round().clamp(0.0, 65535.0) as u16
    } else {
        0
    }
}

/// Writes `map`, its EXR layer named `layer`, its 16-bit PNG values by `png`.
fn write_with(path: &Path, map: &Tensor<f32>, layer: &str, png: fn(f32) -> u16) -> Result<()> {
    let format = Format::of(path)?;
    gastereo_core::files::atomically(path, |tmp| match format {
        Format::Exr => write_exr(tmp, map, layer),
        Format::Pfm => std::fs::write(tmp, pfm_bytes(map)).map_err(|e| Error::file(path, e)),
        Format::Png => png16(map, png).save_with_format(tmp, image::ImageFormat::Png).map_err(|e| Error::file(path, e)),
        Format::Npy => std::fs::write(tmp, npy_bytes(map)).map_err(|e| Error::file(path, e)),
    })
}

fn write_exr(path: &Path, disp: &Tensor<f32>, layer: &str) -> Result<()> {
    use exr::prelude::WritableImage;
    use exr::prelude::{AnyChannel, AnyChannels, Encoding, FlatSamples, Image, Layer, LayerAttributes, SmallVec};
    let (h, w) = dims(disp);
    let channel = AnyChannel::new("Y", FlatSamples::F32(disp.data().to_vec()));
    let channels = AnyChannels::sort(SmallVec::from_vec(vec![channel]));
    let layer = Layer::new((w, h), LayerAttributes::named(layer), Encoding::FAST_LOSSLESS, channels);
    Image::from_layer(layer).write().to_file(path).map_err(|e| Error::file(path, e))
}

fn pfm_bytes(disp: &Tensor<f32>) -> Vec<u8> {
    let (h, w) = dims(disp);
    let mut out = format!("Pf\n{w} {h}\n-1\n").into_bytes();
    for y in (0..h).rev() {
        for &v in &disp.data()[y * w..(y + 1) * w] {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
    out
}

/// KITTI's convention: `max(round(d·256), 1)` (at most 65535) for finite d, so that small and
/// negative predictions stay valid; 0 (invalid) for NaN and infinities.
fn to_png16(d: f32) -> u16 {
    if d.is_finite() {
        (d * 256.0).round().clamp(1.0, 65535.0) as u16
    } else {
        0
    }
}

fn png16(map: &Tensor<f32>, png: fn(f32) -> u16) -> image::ImageBuffer<image::Luma<u16>, Vec<u16>> {
    let (h, w) = dims(map);
    let data: Vec<u16> = map.data().iter().map(|&d| png(d)).collect();
    image::ImageBuffer::from_raw(w as u32, h as u32, data).expect("sized")
}

/// `disp` as the bytes of a file of `format` (a download in the browser, where there are no
/// files), except EXR.
pub fn encode(format: Format, disp: &Tensor<f32>) -> Result<Vec<u8>> {
    encode_with(format, disp, to_png16)
}

/// A confidence map's file bytes, as [`write_confidence`] writes them (EXR: files only).
pub fn encode_confidence(format: Format, conf: &Tensor<f32>) -> Result<Vec<u8>> {
    encode_with(format, conf, confidence_png16)
}

fn encode_with(format: Format, disp: &Tensor<f32>, png: fn(f32) -> u16) -> Result<Vec<u8>> {
    match format {
        Format::Pfm => Ok(pfm_bytes(disp)),
        Format::Npy => Ok(npy_bytes(disp)),
        Format::Png => {
            let mut out = std::io::Cursor::new(Vec::new());
            png16(disp, png)
                .write_to(&mut out, image::ImageFormat::Png)
                .map_err(|e| Error::Invalid(format!("16-bit PNG: {e}")))?;
            Ok(out.into_inner())
        }
        Format::Exr => Err(Error::Invalid("EXR is written to files only".into())),
    }
}

fn npy_bytes(disp: &Tensor<f32>) -> Vec<u8> {
    let (h, w) = dims(disp);
    let mut header = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': ({h}, {w}), }}");
    // Magic (6) + version (2) + length (2) + header + newline, padded to a multiple of 64.
    let pad = (64 - (10 + header.len() + 1) % 64) % 64;
    header.push_str(&" ".repeat(pad));
    header.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    for v in disp.data() {
        out.extend_from_slice(&v.to_le_bytes());
    }
    out
}

/// Reads a disparity map written by [`write()`] (or any file of these formats with one channel).
pub fn read(path: &Path) -> Result<Tensor<f32>> {
    let format = Format::of(path)?;
    if !path.exists() {
        return Err(Error::missing(path));
    }
    let bytes = std::fs::read(path).map_err(|e| Error::file(path, e))?;
    decode(format, &bytes, path)
}

/// [`read()`] of a file's bytes already in memory; `path` names them in errors.
pub fn decode(format: Format, bytes: &[u8], path: &Path) -> Result<Tensor<f32>> {
    let bad = |why: &str| Error::file(path, why);
    match format {
        Format::Exr => {
            use exr::prelude::{ReadChannels, ReadLayers};
            check_exr_size(bytes, path)?;
            let image = exr::prelude::read()
                .no_deep_data()
                .largest_resolution_level()
                .all_channels()
                .first_valid_layer()
                .all_attributes()
                .from_buffered(std::io::Cursor::new(bytes))
                .map_err(|e| Error::file(path, e))?;
            let size = image.layer_data.size;
            let channel = image.layer_data.channel_data.list.first().ok_or_else(|| bad("no channel"))?;
            let data = channel.sample_data.values_as_f32().collect();
            Ok(Tensor::from_vec(&[size.height(), size.width()], data))
        }
        Format::Pfm => {
            let mut fields = Vec::new();
            let mut at = 0;
            while fields.len() < 4 {
                let end = bytes[at..]
                    .iter()
                    .position(|b| b.is_ascii_whitespace())
                    .ok_or_else(|| bad("truncated PFM header"))?;
                if end > 0 {
                    fields.push(String::from_utf8_lossy(&bytes[at..at + end]).into_owned());
                }
                at += end + 1;
            }
            if fields[0] != "Pf" {
                return Err(bad("not a one-channel PFM"));
            }
            let (w, h): (usize, usize) =
                (fields[1].parse().map_err(|_| bad("bad width"))?, fields[2].parse().map_err(|_| bad("bad height"))?);
            let little = fields[3].starts_with('-');
            // The payload must be in the file before anything of the claimed size is allocated.
            let end = w.checked_mul(h).and_then(|n| n.checked_mul(4)).and_then(|n| n.checked_add(at));
            let body = end.and_then(|end| bytes.get(at..end)).ok_or_else(|| bad("truncated PFM data"))?;
            let mut data = vec![0.0; w * h];
            for (i, b) in body.chunks_exact(4).enumerate() {
                let v = if little {
                    f32::from_le_bytes(b.try_into().unwrap())
                } else {
                    f32::from_be_bytes(b.try_into().unwrap())
                };
                data[(h - 1 - i / w) * w + i % w] = v;
            }
            Ok(Tensor::from_vec(&[h, w], data))
        }
        Format::Png => {
            let img = image::load_from_memory_with_format(bytes, image::ImageFormat::Png)
                .map_err(|e| Error::file(path, e))?
                .to_luma16();
            let data = img.pixels().map(|p| p[0] as f32 / 256.0).collect();
            Ok(Tensor::from_vec(&[img.height() as usize, img.width() as usize], data))
        }
        Format::Npy => {
            if !bytes.starts_with(b"\x93NUMPY") || bytes.len() < 10 {
                return Err(bad("not an NPY file"));
            }
            let len = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
            let header = String::from_utf8_lossy(bytes.get(10..10 + len).ok_or_else(|| bad("truncated NPY header"))?);
            if !header.contains("'<f4'") || header.contains("'fortran_order': True") {
                return Err(bad("only little-endian float32 C-order NPY is read"));
            }
            let shape: Vec<usize> = header
                .split("'shape': (")
                .nth(1)
                .and_then(|s| s.split(')').next())
                .ok_or_else(|| bad("no shape in NPY header"))?
                .split(',')
                .filter_map(|v| v.trim().parse().ok())
                .collect();
            let data: Vec<f32> =
                bytes[10 + len..].chunks_exact(4).map(|b| f32::from_le_bytes(b.try_into().unwrap())).collect();
            if shape.len() != 2 || Some(data.len()) != shape[0].checked_mul(shape[1]) {
                return Err(bad("NPY is not a 2-D float32 map"));
            }
            Ok(Tensor::from_vec(&shape, data))
        }
    }
}

/// The exr crate allocates every layer at the size its header states, so a corrupt header could ask
/// for terabytes: refuse headers whose samples could not come from this file (uncompressed: 4 bytes
/// a sample at least, half-floats 2; compressed: at most 1024 samples a byte of the file).
fn check_exr_size(bytes: &[u8], path: &Path) -> Result<()> {
    let file_len = bytes.len() as u128;
    let meta = exr::meta::MetaData::read_from_buffered(std::io::Cursor::new(bytes), false)
        .map_err(|e| Error::file(path, e))?;
    for h in &meta.headers {
        let samples = h.layer_size.width() as u128 * h.layer_size.height() as u128 * h.channels.list.len() as u128;
        let most = match h.compression {
            exr::compression::Compression::Uncompressed => file_len / 2,
            _ => file_len * 1024,
        };
        if samples > most {
            return Err(Error::file(
                path,
                format!(
                    "its header claims {}×{} pixels, more than the file can hold",
                    h.layer_size.width(),
                    h.layer_size.height()
                ),
            ));
        }
    }
    Ok(())
}
