#!/usr/bin/env python3
"""Writes a trained run's weights as gastereo's built-in model: the same tensors, with the model's
name, how it was trained, the maximum disparity `infer` uses by default, the largest
up-sampling it may apply, the disparity regression's window, the left border's fit and the
weighted median's radius and confidence exponent in the metadata.

    python3 scripts/package_default_model.py runs/finetune/model.safetensors \
        assets/default-model/ganet1-synthetic.safetensors \
        --name gastereo-ganet1-synthetic-1 --max-disp 192 --trained "…"

Only the safetensors header changes (8-byte length, JSON, data), so nothing but Python is needed.
With --half the float32 tensors are stored as float16 (half the bytes; gastereo reads them back as
float32): run 17's step 300 scored within 0.02 points of bad-2 and 0.006 px of EPE of its float32
weights on every held-out set (docs/model-card.md).
"""
import argparse
import json
import struct


def read_header(raw):
    (n,) = struct.unpack("<Q", raw[:8])
    return json.loads(raw[8 : 8 + n])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("model")
    ap.add_argument("out")
    ap.add_argument("--name", required=True)
    ap.add_argument("--max-disp", type=int, required=True)
    ap.add_argument("--trained", required=True, help="how: commands, steps, wall time, device")
    ap.add_argument(
        "--max-scale",
        type=float,
        default=1.0,
        help="the largest up-sampling infer applies to pairs with a smaller --max-disp",
    )
    ap.add_argument(
        "--regression-window",
        type=int,
        help="planes on either side of the most probable one that the disparity averages (infer --window)",
    )
    ap.add_argument(
        "--median-radius",
        type=int,
        help="the radius of the weighted median of the disparity, guided by the left image (infer --median)",
    )
    ap.add_argument(
        "--median-confidence",
        type=float,
        help="the weighted median also weighs each neighbour by its confidence to this power (infer --median-confidence)",
    )
    ap.add_argument(
        "--border-fit",
        type=int,
        help="matchable pixels of each row the left border's line is fitted to (infer --border)",
    )
    ap.add_argument("--settings", help="a training checkpoint whose train.* settings the model lacks")
    ap.add_argument("--half", action="store_true", help="store the float32 tensors as float16")
    a = ap.parse_args()
    raw = open(a.model, "rb").read()
    header = read_header(raw)
    meta = header.get("__metadata__", {})
    if a.settings:
        extra = read_header(open(a.settings, "rb").read()).get("__metadata__", {})
        meta.update({k: v for k, v in extra.items() if k.startswith("train.") and k not in meta})
    (n,) = struct.unpack("<Q", raw[:8])
    meta.update({"name": a.name, "max_disp": str(a.max_disp), "trained": a.trained})
    if a.max_scale != 1.0:
        meta["max_scale"] = str(a.max_scale)
    if a.regression_window is not None:
        meta["regression_window"] = str(a.regression_window)
    if a.border_fit is not None:
        meta["border_fit"] = str(a.border_fit)
    if a.median_radius is not None:
        meta["median_radius"] = str(a.median_radius)
    if a.median_confidence is not None:
        meta["median_confidence"] = f"{a.median_confidence:g}"
    data = raw[8 + n :]
    if a.half:
        header, data = halved(header, data)
    header["__metadata__"] = dict(sorted(meta.items()))
    text = json.dumps(header, separators=(",", ":")).encode()
    text += b" " * (-len(text) % 8)  # the data stays 8-byte aligned
    with open(a.out, "wb") as f:
        f.write(struct.pack("<Q", len(text)) + text + data)


def halved(header, data):
    """The header and data with every F32 tensor as F16 (IEEE half, round to nearest)."""
    out, chunks, at = {}, [], 0
    for name, t in sorted(header.items(), key=lambda kv: kv[0]):
        if name == "__metadata__":
            continue
        start, end = t["data_offsets"]
        blob = data[start:end]
        if t["dtype"] == "F32":
            count = len(blob) // 4
            blob = struct.pack(f"<{count}e", *struct.unpack(f"<{count}f", blob))
            t = dict(t, dtype="F16")
        out[name] = dict(t, data_offsets=[at, at + len(blob)])
        chunks.append(blob)
        at += len(blob)
    return out, b"".join(chunks)


if __name__ == "__main__":
    main()
