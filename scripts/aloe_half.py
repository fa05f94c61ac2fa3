"""The Aloe measure of the default-model issue: both views resized with PIL's bicubic filter to
641×555 ((W+1)//2 × (H+1)//2), ground truth disp_left.png[::2, ::2] / 2 (0 = unknown), written as
PNG pairs, a KITTI 16-bit disparity (d·256, exact for halves) and a list file for `gastereo eval`.

    python3 scripts/aloe_half.py   # writes assets/middlebury2006-aloe/half/
"""
from pathlib import Path

import numpy as np
from PIL import Image

src = Path(__file__).resolve().parent.parent / "assets" / "middlebury2006-aloe"
out = src / "half"
out.mkdir(exist_ok=True)
for view in ("left", "right"):
    im = Image.open(src / f"{view}.jpg").convert("RGB")
    half = im.resize(((im.width + 1) // 2, (im.height + 1) // 2), Image.BICUBIC)
    half.save(out / f"{view}.png")
gt = np.asarray(Image.open(src / "disp_left.png"), dtype=np.float64)[::2, ::2] / 2
Image.fromarray(np.round(gt * 256).astype(np.uint16)).save(out / "disp.png")
(out / "list.txt").write_text("left.png right.png disp.png\n")
print(f"{out}: {half.width}×{half.height}, {np.count_nonzero(gt)} pixels with ground truth, max {gt.max()} px")
