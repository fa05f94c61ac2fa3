#!/usr/bin/env python3
"""OpenCV StereoSGBM on the Aloe pair at half resolution, scored as `gastereo eval` scores a model:
the baseline of docs/model-card.md's table (issue 10's measure).

    pip install opencv-python-headless numpy pillow
    python3 scripts/sgbm_aloe.py --out sgbm.pfm   # then: gastereo colorize sgbm.pfm -o sgbm.png

HH mode, 5×5 blocks, P1 = 600 and P2 = 2400 (8 and 32 × 3 channels × 25), numDisparities the
ground truth's maximum rounded up to 16, OpenCV's other defaults; invalid pixels filled from the
background as the KITTI devkit's `interpolateBackground` does. Scored over every pixel with
ground truth: EPE and bad-2.0.
"""
import argparse
import os

import cv2
import numpy as np
from PIL import Image

HERE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "assets", "middlebury2006-aloe", "half")


def fill_background(d):
    """KITTI devkit's interpolateBackground: gaps take the smaller (farther) of their two ends;
    rows, then columns, are extended outwards from their first and last valid pixel."""
    d = d.copy()
    h, w = d.shape
    valid = d >= 0
    for v in range(h):
        row, ok = d[v], valid[v]
        count = 0
        for u in range(w):
            if ok[u]:
                if count >= 1:
                    u1, u2 = u - count, u - 1
                    if u1 > 0 and u2 < w - 1:
                        row[u1 : u2 + 1] = min(row[u1 - 1], row[u2 + 1])
                count = 0
            else:
                count += 1
        idx = np.flatnonzero(ok)
        if idx.size:
            row[: idx[0]] = row[idx[0]]
            row[idx[-1] + 1 :] = row[idx[-1]]
            valid[v] = True
    return d


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", help="writes the filled disparity here (PFM)")
    a = ap.parse_args()
    left = np.array(Image.open(os.path.join(HERE, "left.png")).convert("RGB"))[:, :, ::-1]
    right = np.array(Image.open(os.path.join(HERE, "right.png")).convert("RGB"))[:, :, ::-1]
    gt = np.array(Image.open(os.path.join(HERE, "disp.png"))).astype(np.float64) / 256.0
    nd = int(np.ceil(gt.max() / 16.0)) * 16
    sgbm = cv2.StereoSGBM_create(minDisparity=0, numDisparities=nd, blockSize=5, P1=600, P2=2400,
                                 mode=cv2.STEREO_SGBM_MODE_HH)
    raw = sgbm.compute(left, right).astype(np.float64) / 16.0
    raw[raw < 0] = -1.0
    d = fill_background(raw)
    mask = gt > 0
    err = np.abs(d - gt)[mask]
    print(f"SGBM (numDisparities {nd}, {(raw < 0).mean() * 100:.1f} % filled): "
          f"EPE {err.mean():.3f} px, bad-2 {100 * (err > 2).mean():.2f} % over {mask.sum()} pixels")
    if a.out:
        with open(a.out, "wb") as f:
            f.write(b"Pf\n%d %d\n-1.0\n" % (d.shape[1], d.shape[0]))
            f.write(np.flipud(d).astype("<f4").tobytes())


if __name__ == "__main__":
    main()
