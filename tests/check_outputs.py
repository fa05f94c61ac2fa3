"""Reads the outputs of one `gastereo infer` run (STEM.exr, .npy, .pfm, .png) with readers
independent of gastereo and checks that they hold the same disparities.

    pip install OpenEXR numpy pillow && python tests/check_outputs.py out/aloe   # out/aloe.exr, …
"""
import sys
import numpy as np
import OpenEXR
from PIL import Image

stem = sys.argv[1]
with OpenEXR.File(stem + ".exr") as f:
    ch = f.channels()
    print("EXR channels:", {k: (v.pixels.dtype, v.pixels.shape) for k, v in ch.items()})
    exr = next(iter(ch.values())).pixels.astype(np.float32)
npy = np.load(stem + ".npy")
with open(stem + ".pfm", "rb") as f:
    kind = f.readline().strip(); w, h = map(int, f.readline().split()); scale = float(f.readline())
    pfm = np.frombuffer(f.read(), dtype="<f4" if scale < 0 else ">f4").reshape(h, w)[::-1]
png = np.asarray(Image.open(stem + ".png")).astype(np.float64) / 256.0
print("kind", kind, "shapes", exr.shape, npy.shape, pfm.shape, png.shape, "npy dtype", npy.dtype)
npy = npy.reshape(exr.shape)
same_npy, same_pfm = np.array_equal(exr, npy), np.array_equal(exr, pfm)
print("EXR == NPY:", same_npy, " EXR == PFM:", same_pfm)
# KITTI convention as gastereo writes it: max(round(d*256), 1) clamped to 65535, 0 only for non-finite.
x = (exr * np.float32(256)).astype(np.float64)  # f32 product, rounded half away from zero as Rust does
want = np.clip(np.trunc(x + np.copysign(0.5, x)), 1, 65535) / 256
inside = (exr >= 1 / 256) & (exr <= 255.99)
same_png = np.array_equal(png, want)
print("PNG == clamp(round(EXR*256),1,65535)/256 everywhere:", same_png,
      "; max |PNG - EXR| where 1/256 <= d <= 255.99: %.5f px (%d of %d pixels)" % (np.abs(png - exr)[inside].max(), inside.sum(), exr.size))
print("disparity: min %.3f  mean %.3f  max %.3f, finite: %s" % (exr.min(), exr.mean(), exr.max(), np.isfinite(exr).all()))
sys.exit(0 if same_npy and same_pfm and same_png and np.isfinite(exr).all() else 1)
