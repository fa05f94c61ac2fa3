#!/usr/bin/env python3
"""Writes a trained run's weights as gastereo's built-in model: the same tensors, with the model's
name, how it was trained, the maximum disparity `infer` uses by default, the largest
up-sampling it may apply, the disparity regression's window, the left border's fit and the
weighted median's radius in the metadata.

    python3 scripts/package_default_model.py runs/finetune/model.safetensors \
        assets/default-model/ganet1-synthetic.safetensors \
        --name gastereo-ganet1-synthetic-1 --max-disp 192 --trained "…"

Only the safetensors header changes (8-byte length, JSON, data), so nothing but Python is needed.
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
        "--border-fit",
        type=int,
        help="matchable pixels of each row the left border's line is fitted to (infer --border)",
    )
    ap.add_argument("--settings", help="a training checkpoint whose train.* settings the model lacks")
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
    header["__metadata__"] = dict(sorted(meta.items()))
    text = json.dumps(header, separators=(",", ":")).encode()
    text += b" " * (-len(text) % 8)  # the data stays 8-byte aligned
    with open(a.out, "wb") as f:
        f.write(struct.pack("<Q", len(text)) + text + raw[8 + n :])


if __name__ == "__main__":
    main()
