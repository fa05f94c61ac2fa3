"""Shared pieces of the package's tests: small pairs, their files, and the gastereo command.

The tests run against the package as installed (pip install ./crates/gastereo-py), never
against the source tree. GASTEREO_CLI names the `gastereo` command to compare with (default:
the one on the PATH).
"""

import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

REPO = Path(__file__).resolve().parents[3]
ALOE = REPO / "assets" / "middlebury2006-aloe" / "half"


def textured_pair(height=48, width=112, shift=5, seed=0):
    """uint8 H×W×3 views of random texture `shift` px apart: left (x, y) is right (x − shift, y)."""
    rng = np.random.default_rng(seed)
    base = rng.integers(0, 256, size=(height, width + shift, 3), dtype=np.uint8)
    return np.ascontiguousarray(base[:, :width]), np.ascontiguousarray(base[:, shift:])


@pytest.fixture(scope="session")
def pair():
    return textured_pair()


@pytest.fixture(scope="session")
def pair_files(pair, tmp_path_factory):
    """The small pair as PNG files."""
    folder = tmp_path_factory.mktemp("pair")
    paths = folder / "left.png", folder / "right.png"
    for view, path in zip(pair, paths):
        Image.fromarray(view).save(path)
    return paths


@pytest.fixture(scope="session")
def cli():
    """Runs the gastereo command; its output of a pair read back as a numpy array."""
    command = os.environ.get("GASTEREO_CLI") or shutil.which("gastereo")
    if not command:
        pytest.skip("no gastereo command (set GASTEREO_CLI or put it on the PATH)")

    def run(left, right, out, *flags):
        subprocess.run([command, "infer", str(left), str(right), "-o", str(out), *flags], check=True)
        return np.load(out)

    run.command = command
    return run
