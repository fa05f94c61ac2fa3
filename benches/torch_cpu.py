"""PyTorch on the CPU against gastereo's native CPU backend: the same machine, network, weights,
pair, shape and threads.

PyTorch runs the independent implementation of the official GA-Net in
tests/fixtures/ganet_reference.py (SGA and LGA as tensor ops, as PyTorch users without the CUDA
extensions run it), float32, eval mode, no_grad. gastereo runs as a whole `gastereo infer --device
cpu` process (reading the PNGs and the weights, writing the disparity), timed from outside. The
weights are the deterministic ones both sides share (`load_synthetic`), written to safetensors for
gastereo; the pair is a crop of the Aloe pair in assets/. Prints both times, the ratio (PyTorch
time / gastereo time) and the largest disparity difference between the two.

    pip install torch numpy safetensors pillow
    cargo build --release
    python benches/torch_cpu.py --arch ganet11 --height 240 --width 624 --threads 2
"""
import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np
import torch
from PIL import Image
from safetensors.torch import save_file

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "tests", "fixtures"))
from ganet_reference import GANet, load_synthetic  # noqa: E402

MULTIPLE = 48


def standardized(path):
    """The official preprocessing: per channel, minus the mean, over the population standard
    deviation (in float64), zero-padded at the top and the left to a multiple of 48."""
    rgb = np.asarray(Image.open(path).convert("RGB"), dtype=np.float64).transpose(2, 0, 1)
    mean = rgb.mean(axis=(1, 2), keepdims=True)
    std = rgb.std(axis=(1, 2), keepdims=True)
    x = (rgb - mean) / np.where(std > 0, std, 1.0)
    _, h, w = x.shape
    ph, pw = -(-h // MULTIPLE) * MULTIPLE, -(-w // MULTIPLE) * MULTIPLE
    out = np.zeros((3, ph, pw), dtype=np.float32)
    out[:, ph - h:, pw - w:] = x
    return torch.from_numpy(out)[None], (ph - h, pw - w)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--arch", default="ganet11", choices=["ganet11", "ganet-deep"])
    ap.add_argument("--height", type=int, default=240)
    ap.add_argument("--width", type=int, default=624)
    ap.add_argument("--threads", type=int, default=os.cpu_count())
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--max-disp", type=int, default=192)
    ap.add_argument("--gastereo", default=os.path.join(ROOT, "target", "release", "gastereo"))
    args = ap.parse_args()
    torch.set_num_threads(args.threads)

    work = tempfile.mkdtemp(prefix="gastereo-torch-cpu-")
    pair = []
    for view in ["left", "right"]:
        img = Image.open(os.path.join(ROOT, "assets", "middlebury2006-aloe", f"{view}.jpg"))
        x0, y0 = (img.width - args.width) // 2, (img.height - args.height) // 2
        path = os.path.join(work, f"{view}.png")
        img.crop((x0, y0, x0 + args.width, y0 + args.height)).save(path)
        pair.append(path)

    model = GANet(args.max_disp, args.arch == "ganet-deep")
    load_synthetic(model, 1)
    model = model.eval()
    weights = os.path.join(work, f"{args.arch}.safetensors")
    state = {k: v.contiguous() for k, v in model.state_dict().items() if not k.endswith("num_batches_tracked")}
    save_file(state, weights, metadata={"arch": args.arch, "max_disp": str(args.max_disp)})

    (left, (top, lft)), (right, _) = standardized(pair[0]), standardized(pair[1])
    torch_times = []
    with torch.no_grad():
        for i in range(args.repeat + 1):
            start = time.perf_counter()
            disp = model(left, right)
            if i > 0:  # the first run warms up
                torch_times.append(time.perf_counter() - start)
    torch_disp = disp[0, top:, lft:].numpy()

    out = os.path.join(work, "disp.npy")
    command = [args.gastereo, "infer", pair[0], pair[1], "-o", out, "--model", weights,
               "--device", "cpu", "--threads", str(args.threads)]
    ours = []
    for _ in range(args.repeat):
        start = time.perf_counter()
        subprocess.run(command, check=True, capture_output=True)
        ours.append(time.perf_counter() - start)
    diff = float(np.abs(np.load(out) - torch_disp).max())

    t, g = statistics.median(torch_times), statistics.median(ours)
    print(f"{args.arch} {args.width}x{args.height}, {args.threads} threads, torch {torch.__version__}:")
    print(f"  PyTorch (forward, median of {args.repeat}):                   {t:8.2f} s")
    print(f"  gastereo infer --device cpu (whole process, median of {args.repeat}): {g:8.2f} s")
    print(f"  ratio PyTorch / gastereo: {t / g:.2f}; max |disparity difference| {diff:.2e} px")


if __name__ == "__main__":
    main()
