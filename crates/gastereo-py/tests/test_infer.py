"""gastereo.infer and gastereo.Model: the same maps as the command, from every kind of input."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from PIL import Image

import gastereo
from conftest import ALOE


def test_a_path_pair_gives_the_commands_map_bit_for_bit(pair_files, cli, tmp_path):
    left, right = pair_files
    expected = cli(left, right, tmp_path / "d.npy", "--device", "cpu")
    got = gastereo.infer(str(left), str(right), device="cpu")
    assert got.dtype == np.float32 and got.shape == expected.shape
    assert np.array_equal(got, expected)


def test_flags_give_the_commands_map_bit_for_bit(pair_files, cli, tmp_path):
    left, right = pair_files
    expected = cli(left, right, tmp_path / "d.npy", "--device", "cpu", "--max-disp", "24", "--threads", "1")
    got = gastereo.infer(left, right, max_disp=24, device="cpu", threads=1)
    assert np.array_equal(got, expected)


def test_the_aloe_pair_gives_the_commands_map_bit_for_bit(cli, tmp_path):
    left, right = ALOE / "left.png", ALOE / "right.png"
    expected = cli(left, right, tmp_path / "d.npy")
    got = gastereo.infer(left, right)
    assert got.shape == (555, 641)
    assert np.array_equal(got, expected)


def test_arrays_give_the_files_map(pair, pair_files):
    from_files = gastereo.infer(*pair_files, device="cpu")
    assert np.array_equal(gastereo.infer(*pair, device="cpu"), from_files)
    left, right = pair
    # Not contiguous: a view of every other column of a wider array.
    wide = [np.repeat(v, 2, axis=1)[:, ::2] for v in pair]
    assert not wide[0].flags["C_CONTIGUOUS"]
    assert np.array_equal(gastereo.infer(*wide, device="cpu"), from_files)
    floats = [v.astype(np.float32) / np.float32(255) for v in pair]
    assert np.array_equal(gastereo.infer(*floats, device="cpu"), from_files)
    in_255 = [v.astype(np.float32) for v in pair]
    assert np.array_equal(gastereo.infer(*in_255, device="cpu"), from_files)
    doubles = [v.astype(np.float64) / 255 for v in pair]
    assert np.array_equal(gastereo.infer(*doubles, device="cpu"), from_files)
    alpha = np.full(left.shape[:2] + (1,), 7, dtype=np.uint8)
    rgba = [np.concatenate([v, alpha], axis=2) for v in pair]
    assert np.array_equal(gastereo.infer(*rgba, device="cpu"), from_files)


def test_gray_arrays_give_their_gray_files_map(pair, tmp_path):
    gray = [v[:, :, 1].copy() for v in pair]
    paths = [tmp_path / "left.png", tmp_path / "right.png"]
    for g, path in zip(gray, paths):
        Image.fromarray(g).save(path)
    expected = gastereo.infer(*paths, device="cpu")
    assert np.array_equal(gastereo.infer(*gray, device="cpu"), expected)
    assert np.array_equal(gastereo.infer(*[g[:, :, None] for g in gray], device="cpu"), expected)
    # The same gray as RGB: the same map but for the last bits of the conversion.
    as_rgb = gastereo.infer(*[np.repeat(g[:, :, None], 3, axis=2) for g in gray], device="cpu")
    assert np.abs(as_rgb - expected).max() < 0.01


def test_sixteen_bit_arrays_match_eight_bit_ones(pair):
    eight = gastereo.infer(*pair, device="cpu")
    sixteen = gastereo.infer(*[v.astype(np.uint16) * 257 for v in pair], device="cpu")
    # v·257/65535 and v/255 differ in the last bit of a float at most.
    assert np.abs(sixteen - eight).max() < 0.05


def test_the_map_finds_the_shift(pair):
    disp = gastereo.infer(*pair, device="cpu")
    # Away from the left border (no match there), the map is the 5 px the views are apart.
    assert abs(float(np.median(disp[:, 16:])) - 5.0) < 0.25


def test_a_model_is_kept_and_describes_itself(pair):
    model = gastereo.Model(device="cpu", threads=1)
    assert model.arch == "ganet-1r2"
    assert model.max_disp == 192
    assert model.metadata["name"] == gastereo.BUILTIN_MODEL
    assert "CPU" in model.device
    assert gastereo.BUILTIN_MODEL in model.name and gastereo.BUILTIN_MODEL in repr(model)
    assert model.last_run is None
    first = model.infer(*pair)
    assert model.last_run.startswith("range found")
    assert np.array_equal(model.infer(*pair), first)
    assert np.array_equal(first, gastereo.infer(*pair, device="cpu", threads=1))


def test_a_given_range_is_the_models_max_disp(pair):
    assert gastereo.Model(max_disp=48, device="cpu").max_disp == 48


def test_the_version_and_the_built_in_model_are_the_commands(cli):
    printed = subprocess.run([cli.command, "--version"], check=True, capture_output=True, text=True).stdout
    assert gastereo.__version__ in printed
    assert gastereo.BUILTIN_MODEL in printed
    assert gastereo.BUILTIN_MODEL.startswith("gastereo-ganet1r2-synthetic")


def test_devices_end_with_the_cpu_backends():
    found = gastereo.devices()
    assert [d["device"] for d in found[-2:]] == ["cpu", "ref"]
    assert found[-2]["threads"] >= 1 and found[-1]["threads"] == 1
    for d in found:
        assert set(d) == {"device", "name", "type", "backend", "driver", "threads"}
    assert all(d["device"] == "gpu" for d in found[:-2])


def test_the_map_owns_its_memory(pair):
    disp = gastereo.infer(*pair, device="cpu")
    assert disp.flags["C_CONTIGUOUS"] and disp.flags["WRITEABLE"]
    disp[0, 0] = -1.0  # a caller may write into it
    assert disp[0, 0] == -1.0


def test_a_typed_package():
    root = Path(gastereo.__file__).parent
    assert (root / "py.typed").exists()
    assert any(root.glob("*.pyi"))


def test_the_gpu_gives_the_cpus_map(pair):
    if not any(d["device"] == "gpu" for d in gastereo.devices()):
        pytest.skip("no GPU adapter (mesa-vulkan-drivers adds lavapipe)")
    model = gastereo.Model(device="gpu")
    assert model.device == gastereo.devices()[0]["name"]
    small = [v[:32, :64] for v in pair]
    assert np.abs(model.infer(*small) - gastereo.infer(*small, device="cpu")).max() < 1e-3


def test_no_runtime_dir_complaints_without_one(pair_files):
    # A server shell or a container has no XDG_RUNTIME_DIR; Mesa complains for each Vulkan instance.
    env = {k: v for k, v in os.environ.items() if k != "XDG_RUNTIME_DIR"}
    script = (
        "import gastereo, os, sys; gastereo.devices(); "
        f"gastereo.infer({str(pair_files[0])!r}, {str(pair_files[1])!r}); "
        "print(os.environ['XDG_RUNTIME_DIR'])"
    )
    done = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, check=True)
    assert "XDG_RUNTIME_DIR" not in done.stderr, done.stderr
    private = Path(done.stdout.strip())
    assert private.name.startswith("gastereo-runtime-") and not private.exists()


def test_confidence_comes_with_the_same_map_and_matches_the_command(pair_files, cli, tmp_path):
    left, right = pair_files
    disp, conf = gastereo.infer(left, right, device="cpu", confidence=True)
    assert np.array_equal(disp, gastereo.infer(left, right, device="cpu"))
    assert conf.dtype == np.float32 and conf.shape == disp.shape
    assert conf.min() >= 0.0 and conf.max() <= 1.0 + 1e-6
    cli(left, right, tmp_path / "d.npy", "--device", "cpu", "--confidence", str(tmp_path / "c.npy"))
    assert np.array_equal(conf, np.load(tmp_path / "c.npy"))
    model = gastereo.Model(device="cpu")
    again, sure = model.infer(left, right, confidence=True)
    assert np.array_equal(again, disp) and np.array_equal(sure, conf)
    assert np.array_equal(model.infer(left, right), disp)


def test_bf16_gives_the_commands_bf16_map_and_f32s_within_a_fraction_of_a_pixel(pair_files, cli, tmp_path):
    left, right = pair_files
    expected = cli(left, right, tmp_path / "d.npy", "--device", "cpu", "--precision", "bf16")
    got = gastereo.infer(left, right, device="cpu", precision="bf16")
    assert np.array_equal(got, expected)
    model = gastereo.Model(device="cpu", precision="bf16")
    assert "bf16" in model.device
    assert np.array_equal(model.infer(left, right), expected)
    f32 = gastereo.infer(left, right, device="cpu")
    assert np.mean(np.abs(got - f32)) < 0.25
    with pytest.raises(ValueError, match="precision"):
        gastereo.infer(left, right, precision="f16")
