#!/usr/bin/env bash
# The Aloe figures of docs/model-card.md: the built-in model (`gastereo eval`) and OpenCV's SGBM on the
# half-resolution Aloe pair, scored alike (the model with no flags: the range it finds; SGBM given the
# true range), and the picture of both (assets/readme/aloe.jpg).
#
#     pip install opencv-python-headless numpy pillow   # for the SGBM baseline and the picture
#     bash scripts/aloe_report.sh [OUT_DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
out="${1:-aloe-report}"
half=assets/middlebury2006-aloe/half
mkdir -p "$out"
cargo build --release -q
gastereo=target/release/gastereo
white=$(python3 -c "from PIL import Image; import numpy as np; print(np.array(Image.open('$half/disp.png')).max() / 256)")
# The range SGBM is given: the ground truth's maximum rounded up to 16 (112 px).
range=$(python3 -c "import math; print(math.ceil($white / 16) * 16)")
"$gastereo" eval --data "$half/list.txt" --json "$out/gastereo.json" --save "$out"
# Every disparity panel in the same colours: 0 to the ground truth's largest disparity.
"$gastereo" colorize "$out/000000.pfm" -o "$out/000000.png" --range "0:$white"
python3 scripts/sgbm_aloe.py --out "$out/sgbm.pfm" | tee "$out/sgbm.txt"
"$gastereo" colorize "$half/disp.png" -o "$out/gt.png" --range "0:$white"
"$gastereo" colorize "$out/sgbm.pfm" -o "$out/sgbm.png" --range "0:$white"
"$gastereo" colorize "$out/sgbm.pfm" --gt "$half/disp.png" -o "$out/sgbm-errors.png"
python3 scripts/aloe_picture.py "$out" assets/readme/aloe.jpg
