"""The model card's picture of the worst held-out scenes: from `scripts/heldout.sh`'s sets and the
folders its `SAVE=DIR` run wrote (`eval --save`, one per set and mode), the scenes with the largest
bad-2.0 over all sets, a row each: left view, ground truth and the map in the same colours (0 to the
scene's largest true disparity), and the errors (blue within 2 px, red beyond).

    pip install numpy pillow
    SAVE=/tmp/saved MODES=found bash scripts/heldout.sh /tmp/heldout
    python3 scripts/worst_picture.py /tmp/heldout /tmp/saved assets/readme/worst.jpg [--count 3]
"""
import argparse
import csv
import subprocess
import tempfile
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw


def read_pfm(path):
    with open(path, "rb") as f:
        kind = f.readline().strip()
        width, height = map(int, f.readline().split())
        scale = float(f.readline())
        channels = 3 if kind == b"PF" else 1
        data = np.frombuffer(f.read(), dtype="<f4" if scale < 0 else ">f4")
    return data.reshape(height, width, channels)[::-1, :, 0]


def worst(saved, mode, count):
    """(set, index, bad-2, EPE) of the `count` worst scenes, from each set's metrics.csv."""
    rows = []
    for metrics in sorted(Path(saved).glob(f"*-{mode}/metrics.csv")):
        name = metrics.parent.name[: -len(mode) - 1]
        with open(metrics) as f:
            for index, row in enumerate(csv.DictReader(f)):
                rows.append((name, index, float(row["bad2"]), float(row["epe"])))
    return sorted(rows, key=lambda r: -r[2])[:count]


def colorize(gastereo, disp, top, out):
    subprocess.run([gastereo, "colorize", str(disp), "-o", str(out), "--range", f"0:{top}"], check=True,
                   capture_output=True)
    return Image.open(out).convert("RGB")


def main():
    p = argparse.ArgumentParser()
    p.add_argument("heldout")
    p.add_argument("saved")
    p.add_argument("out")
    p.add_argument("--count", type=int, default=3)
    p.add_argument("--mode", default="found")
    p.add_argument("--width", type=int, default=1080)
    p.add_argument("--gastereo", default="target/release/gastereo")
    a = p.parse_args()
    strip = 20
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name, index, bad2, epe in worst(a.saved, a.mode, a.count):
            scene = Path(a.heldout) / name / f"{index:06d}"
            saved = Path(a.saved) / f"{name}-{a.mode}" / f"{index:06d}"
            gt = Path(f"{scene}_disp.pfm")
            truth = read_pfm(gt)
            top = float(np.nanmax(np.where(np.isfinite(truth), truth, np.nan)))
            panels = [
                Image.open(f"{scene}_left.png").convert("RGB"),
                colorize(a.gastereo, gt, top, Path(tmp) / "gt.png"),
                colorize(a.gastereo, f"{saved}.pfm", top, Path(tmp) / "map.png"),
                Image.open(f"{saved}-errors.png").convert("RGB"),
            ]
            rows.append((f"{name} {index}: bad-2 {bad2:.1f} %, EPE {epe:.1f} px (left, truth, map, errors)", panels))
    w = a.width // 4
    heights = [round(panels[0].height * w / panels[0].width) for _, panels in rows]
    sheet = Image.new("RGB", (4 * w, sum(heights) + strip * len(rows)), "white")
    draw = ImageDraw.Draw(sheet)
    y = 0
    for (caption, panels), h in zip(rows, heights):
        draw.text((6, y + 4), caption, fill="black")
        for i, panel in enumerate(panels):
            sheet.paste(panel.resize((w, h), Image.LANCZOS), (i * w, y + strip))
        y += h + strip
    sheet.save(a.out, quality=85)
    for caption, _ in rows:
        print(caption)


if __name__ == "__main__":
    main()
