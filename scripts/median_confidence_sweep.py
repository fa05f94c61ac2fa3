"""The sweep that chose the weighted median's confidence exponent (docs/model-card.md, "The median
weighed by confidence"): the built-in model's maps before the median and their confidence, for
every held-out scene, filtered here by the command's weighted median (radius 6, samples 3 px apart,
colour weight e^(-sum|dRGB|/60)) with each sample also weighed by (c + 0.05)^gamma; bad-2.0 and
EPE, frame means, per set and gamma. At gamma 0 it gives the command's plain median's figures.

    pip install numpy pillow
    bash scripts/heldout.sh /tmp/heldout            # makes the sets (MODES=found is enough)
    for s in A B C D E F G H I J K; do mkdir -p /tmp/maps/$s
      while read -r l r _; do i=${l%_left.png}
        target/release/gastereo infer /tmp/heldout/$s/$l /tmp/heldout/$s/$r -o /tmp/maps/$s/${i}_d.pfm \\
          --confidence /tmp/maps/$s/${i}_c.pfm --median 0 --device cpu
      done < /tmp/heldout/$s/list.txt; done
    python3 scripts/median_confidence_sweep.py /tmp/heldout /tmp/maps ABCDEFGHIJK 0 0.5 1 2
"""
import sys
from pathlib import Path

import numpy as np
from PIL import Image

RADIUS, STRIDE, SIGMA, FLOOR = 6, 3, 60.0, 0.05


def read_pfm(path):
    with open(path, "rb") as f:
        f.readline()
        width, height = map(int, f.readline().split())
        scale = float(f.readline())
        data = np.frombuffer(f.read(), dtype="<f4" if scale < 0 else ">f4")
    return data.reshape(height, width)[::-1].astype(np.float32)


def weighted_median(disp, conf, rgb, gamma):
    """The smallest disparity whose samples at or below it carry half the weight, per pixel."""
    h, w = disp.shape
    ys, xs = np.arange(h)[:, None], np.arange(w)[None, :]
    say = (np.clip(np.nan_to_num(conf), 0, 1) + FLOOR) ** gamma
    values, weights = [], []
    for dy in range(-RADIUS, RADIUS + 1, STRIDE):
        sy = np.clip(ys + dy, 0, h - 1)
        for dx in range(-RADIUS, RADIUS + 1, STRIDE):
            sx = np.clip(xs + dx, 0, w - 1)
            weights.append(np.exp(-np.abs(rgb[sy, sx] - rgb).sum(-1) / SIGMA) * say[sy, sx])
            values.append(disp[sy, sx])
    v, wt = np.stack(values, -1), np.stack(weights, -1).astype(np.float32)
    order = np.argsort(v, -1, kind="stable")
    v, wt = np.take_along_axis(v, order, -1), np.take_along_axis(wt, order, -1)
    run = np.cumsum(wt, -1)
    k = np.argmax(run >= 0.5 * run[..., -1:], -1)
    return np.take_along_axis(v, k[..., None], -1)[..., 0]


def main():
    heldout, maps, sets = Path(sys.argv[1]), Path(sys.argv[2]), sys.argv[3]
    gammas = [float(g) for g in sys.argv[4:]]
    means = {g: [] for g in gammas}
    for s in sets:
        scores = {g: [] for g in gammas}
        for d in sorted((maps / s).glob("*_d.pfm")):
            i = d.name[:6]
            gt = read_pfm(heldout / s / f"{i}_disp.pfm")
            ok = np.isfinite(gt) & (gt > 0)
            rgb = np.asarray(Image.open(heldout / s / f"{i}_left.png").convert("RGB"), np.float32)
            disp, conf = read_pfm(d), read_pfm(maps / s / f"{i}_c.pfm")
            for g in gammas:
                err = np.abs(weighted_median(disp, conf, rgb, g) - gt)[ok]
                scores[g].append((100 * np.mean(err > 2), err.mean()))
        cells = []
        for g in gammas:
            bad2, epe = np.mean(scores[g], 0)
            means[g].append(bad2)
            cells.append(f"gamma {g:g}: bad-2 {bad2:.2f} %, EPE {epe:.3f} px")
        print(s, "; ".join(cells), flush=True)
    for g in gammas:
        print(f"gamma {g:g}: mean bad-2 over {sets} {np.mean(means[g]):.2f} %")


if __name__ == "__main__":
    main()
