#!/usr/bin/env python3
"""Where the bad pixels (|d - gt| > 2) of half-resolution Aloe disparity maps lie: the left border
the right image never shows, the leaves (ground truth above 42 px) and their nearest tips, the
background beside them and the far background, the regions taken from the ground truth.

    pip install opencv-python-headless numpy pillow
    gastereo eval --data assets/middlebury2006-aloe/half/list.txt --save out/
    python3 scripts/aloe_regions.py out/000000.pfm
"""
import sys
from pathlib import Path

import cv2
import numpy as np
from PIL import Image

GT = Path(__file__).resolve().parent.parent / "assets/middlebury2006-aloe/half/disp.png"
LEAF = 42.0


def read_pfm(path):
    with open(path, "rb") as f:
        if f.readline().strip() != b"Pf":
            sys.exit(f"{path}: not a one-channel PFM")
        w, h = map(int, f.readline().split())
        scale = float(f.readline())
        data = np.frombuffer(f.read(), dtype="<f4" if scale < 0 else ">f4", count=w * h)
    return np.flipud(data.reshape(h, w)).astype(np.float64)


def regions(gt):
    ok = gt > 0
    x = np.arange(gt.shape[1])[None, :]
    border = ok & (x < gt)
    leaf = ok & (gt > LEAF) & ~border
    # Distance of every pixel to the nearest leaf pixel.
    dist = cv2.distanceTransform((gt <= LEAF).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    bg = ok & (gt <= LEAF) & ~border
    return ok, [
        ("left border (x < d)", border),
        ("leaves (> 42 px)", leaf),
        ("  their tips (60-80 px)", leaf & (gt >= 60) & (gt <= 80)),
        ("background <= 3 px from a leaf", bg & (dist <= 3)),
        ("background 3-12 px from a leaf", bg & (dist > 3) & (dist <= 12)),
        ("far background", bg & (dist > 12)),
    ]


def main():
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    gt = np.asarray(Image.open(GT)).astype(np.float64) / 256.0
    ok, parts = regions(gt)
    for path in sys.argv[1:]:
        d = read_pfm(path)
        if d.shape != gt.shape:
            sys.exit(f"{path}: {d.shape[1]}x{d.shape[0]}, the half-resolution pair is {gt.shape[1]}x{gt.shape[0]}")
        err = d - gt
        bad = ok & (np.abs(err) > 2)
        print(f"{path}: EPE {np.abs(err)[ok].mean():.3f} px, bad-2.0 {100 * bad.sum() / ok.sum():.2f} %")
        for name, m in parts:
            print(
                f"  {name:32s} {100 * m.sum() / ok.sum():5.1f} % of the pixels, {100 * (bad & m).sum() / m.sum():5.1f} % bad, "
                f"{100 * (bad & m).sum() / bad.sum():5.1f} % of the bad ones, error {err[m].mean():+.2f} px on average, "
                f"median {np.median(err[m]):+.2f}"
            )


if __name__ == "__main__":
    main()
