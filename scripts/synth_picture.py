"""A picture of synthetic scenes as `gastereo synth` makes them: a row a scene, its left view, its
right view and its ground truth (KITTI colours), for the docs' pictures of what training sees.

    pip install pillow
    python3 scripts/synth_picture.py assets/readme/camera.jpg --seed 12000000 --count 2 \
        -- --solid 0.5 --camera 1
    python3 scripts/synth_picture.py assets/readme/thin.jpg --seed 13000000 --count 2 \
        -- --solid 1 --thin 1

The flags after `--` go to `gastereo synth` (size 192×448, disparities up to 128 unless given).
"""
import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from PIL import Image


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("out")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--count", type=int, default=2)
    ap.add_argument("--width", type=int, default=900, help="the picture's width in pixels")
    argv = sys.argv[1:]
    split = argv.index("--") if "--" in argv else len(argv)
    args = ap.parse_args(argv[:split])
    args.synth = argv[split + 1 :]
    gastereo = os.environ.get("GASTEREO", "target/release/gastereo")
    with tempfile.TemporaryDirectory() as tmp:
        flags = ["--size", "192x448", "--max-disp", "128"] + args.synth
        subprocess.run(
            [gastereo, "synth", "--out", tmp, "--count", str(args.count), "--seed", str(args.seed)] + flags,
            check=True,
            capture_output=True,
        )
        rows = []
        for i in range(args.count):
            names = [f"{i:06}_left.png", f"{i:06}_right.png", f"{i:06}_disp_color.png"]
            rows.append([Image.open(Path(tmp) / n).convert("RGB") for n in names])
    w, h = rows[0][0].size
    sheet = Image.new("RGB", (3 * w, len(rows) * h))
    for r, row in enumerate(rows):
        for c, im in enumerate(row):
            sheet.paste(im, (c * w, r * h))
    scale = args.width / sheet.width
    sheet = sheet.resize((args.width, round(sheet.height * scale)), Image.LANCZOS)
    sheet.save(args.out, quality=82)
    print(f"{args.out}: {sheet.width}×{sheet.height}, {Path(args.out).stat().st_size // 1024} KB")


if __name__ == "__main__":
    main()
