#!/usr/bin/env bash
# The before/after picture of docs/adapt.md: the Aloe pair (half size, the development pair)
# adapted on its own images (no ground truth), then the built-in model's and the adapted model's
# disparities and errors (blue within 2 px, red beyond), each panel at half the pair's size.
#
#     bash scripts/adapt_picture.sh ADAPTED.safetensors OUT_DIR [PICTURE.jpg]
set -euo pipefail
cd "$(dirname "$0")/.."
adapted="$1"
out="$2"
picture="${3:-assets/readme/adapt.jpg}"
half=assets/middlebury2006-aloe/half
gastereo=${GASTEREO:-target/release/gastereo}
python=${PYTHON:-python3}
mkdir -p "$out/before" "$out/after"
"$gastereo" eval --data "$half/list.txt" --device cpu --save "$out/before" | tee "$out/before.txt"
"$gastereo" eval --data "$half/list.txt" --device cpu --model "$adapted" --save "$out/after" | tee "$out/after.txt"
white=$("$python" -c "from PIL import Image; import numpy as np; print(np.array(Image.open('$half/disp.png')).max() / 256)")
for side in before after; do
    "$gastereo" colorize "$out/$side/000000.pfm" -o "$out/$side/disp.png" --range "0:$white"
done
"$gastereo" colorize "$half/disp.png" -o "$out/gt.png" --range "0:$white"
"$python" - "$out" "$picture" "$half/left.png" <<'PY'
import sys
from PIL import Image, ImageDraw
out, picture, left = sys.argv[1:4]
panels = [
    (left, "left image"), (f"{out}/gt.png", "ground truth"),
    (f"{out}/before/disp.png", "built-in model"), (f"{out}/after/disp.png", "adapted on the pair itself"),
    (f"{out}/before/000000-errors.png", "built-in model: errors"), (f"{out}/after/000000-errors.png", "adapted: errors"),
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
sheet.save(picture, quality=85)
PY
echo "$picture"
