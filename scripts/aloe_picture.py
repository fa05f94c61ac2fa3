#!/usr/bin/env python3
"""The Aloe picture of docs/model-card.md from scripts/aloe_report.sh's folder: the left image and the ground
truth, then gastereo's and SGBM's disparities and errors (blue within 2 px, red beyond; black:
no ground truth), each panel at half the pair's size, as one JPEG."""
import os
import sys

from PIL import Image, ImageDraw

HALF = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "assets", "middlebury2006-aloe", "half")


def main():
    folder, out = sys.argv[1], sys.argv[2]
    panels = [
        (os.path.join(HALF, "left.png"), "left image"),
        (os.path.join(folder, "gt.png"), "ground truth"),
        (os.path.join(folder, "000000.png"), "gastereo (built-in model)"),
        (os.path.join(folder, "000000-errors.png"), "gastereo errors"),
        (os.path.join(folder, "sgbm.png"), "OpenCV SGBM"),
        (os.path.join(folder, "sgbm-errors.png"), "SGBM errors"),
    ]
    images = [Image.open(p).convert("RGB") for p, _ in panels]
    w, h = images[0].width // 2, images[0].height // 2
    sheet = Image.new("RGB", (2 * w, 3 * h), "white")
    draw = ImageDraw.Draw(sheet)
    for k, (img, (_, label)) in enumerate(zip(images, panels)):
        x, y = (k % 2) * w, (k // 2) * h
        sheet.paste(img.resize((w, h), Image.LANCZOS), (x, y))
        draw.rectangle([x, y, x + 7 * len(label) + 8, y + 16], fill="white")
        draw.text((x + 4, y + 2), label, fill="black")
    sheet.save(out, quality=88)


if __name__ == "__main__":
    main()
