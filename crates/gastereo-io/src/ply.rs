//! Point clouds as binary little-endian PLY: `x y z` floats and `red green blue` bytes per point,
//! in the left camera's coordinates (x right, y down, z forward, in the baseline's unit), which
//! MeshLab, CloudCompare and Open3D open.

use crate::camera::Camera;
use crate::images::RgbImage;
use gastereo_core::{Error, Result, Tensor};
use std::path::Path;

/// The points of every pixel with a finite depth (unknown pixels, NaN, have none), coloured from
/// `left`; returns how many were written. Written whole or not at all.
pub fn write(path: &Path, disp: &Tensor<f32>, left: &RgbImage, camera: &Camera) -> Result<usize> {
    let [h, w] = *disp.shape() else { panic!("a disparity map is H × W") };
    if (left.width, left.height) != (w, h) {
        return Err(Error::Invalid(format!(
            "the disparity map is {w}×{h} but the left image {}×{}",
            left.width, left.height
        )));
    }
    let (cx, cy) = camera.principal_point(w, h);
    let mut body = Vec::new();
    let mut count = 0;
    for (i, &d) in disp.data().iter().enumerate() {
        let z = camera.depth(d);
        if !z.is_finite() {
            continue;
        }
        let (u, v) = ((i % w) as f64, (i / w) as f64);
        let z = z as f64;
        for c in [(u - cx) * z / camera.focal, (v - cy) * z / camera.focal, z] {
            body.extend_from_slice(&(c as f32).to_le_bytes());
        }
        for c in 0..3 {
            body.push((left.planes[c * w * h + i].clamp(0.0, 1.0) * 255.0).round() as u8);
        }
        count += 1;
    }
    let header = format!(
        "ply\nformat binary_little_endian 1.0\ncomment gastereo: left camera coordinates, x right, y down, z forward, in {}\nelement vertex {count}\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n",
        camera.unit
    );
    gastereo_core::files::atomically(path, |tmp| {
        let mut bytes = header.into_bytes();
        bytes.extend_from_slice(&body);
        std::fs::write(tmp, bytes).map_err(|e| Error::file(path, e))
    })?;
    Ok(count)
}
