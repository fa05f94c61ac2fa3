"""Puts a pair's confidence beside its errors, from `gastereo eval --save DIR` (DIR/000000-confidence.png
and DIR/000000-errors.png): a picture for the README, with a caption strip under each half.

    pip install pillow && python scripts/confidence_picture.py DIR out.jpg [--width 900]
"""
import argparse
from pathlib import Path

from PIL import Image, ImageDraw


def main():
    p = argparse.ArgumentParser()
    p.add_argument("dir")
    p.add_argument("out")
    p.add_argument("--width", type=int, default=900)
    p.add_argument("--index", default="000000")
    a = p.parse_args()
    halves = [
        (Image.open(Path(a.dir) / f"{a.index}-confidence.png").convert("RGB"), "confidence (magma, 0 to 1)"),
        (Image.open(Path(a.dir) / f"{a.index}-errors.png").convert("RGB"), "errors (blue within 2 px, red beyond)"),
    ]
    w = a.width // 2
    h = round(halves[0][0].height * w / halves[0][0].width)
    strip = 22
    out = Image.new("RGB", (2 * w, h + strip), "white")
    draw = ImageDraw.Draw(out)
    for k, (img, caption) in enumerate(halves):
        out.paste(img.resize((w, h), Image.LANCZOS), (k * w, 0))
        draw.text((k * w + 6, h + 5), caption, fill="black")
    out.save(a.out, quality=70)


if __name__ == "__main__":
    main()
