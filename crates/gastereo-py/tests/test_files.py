"""Disparity files written and read back, and their pictures."""

import numpy as np
import pytest

import gastereo


@pytest.fixture
def disp():
    rng = np.random.default_rng(1)
    return (rng.random((7, 11)) * 90).astype(np.float32)


@pytest.mark.parametrize("ext", ["pfm", "exr", "npy"])
def test_float_formats_round_trip_exactly(tmp_path, disp, ext):
    path = tmp_path / f"d.{ext}"
    gastereo.write_disparity(path, disp)
    back = gastereo.read_disparity(path)
    assert back.dtype == np.float32 and np.array_equal(back, disp)
    if ext == "npy":
        assert np.array_equal(np.load(path), disp)


def test_kitti_png_keeps_a_256th_of_a_pixel(tmp_path, disp):
    path = tmp_path / "d.png"
    gastereo.write_disparity(str(path), disp.astype(np.float64))
    back = gastereo.read_disparity(path)
    assert np.abs(back - disp).max() <= 0.5 / 256 + 1e-6


def test_colours_of_the_kitti_scale():
    disp = np.array([[0.0, 50.0, 100.0, np.nan]], dtype=np.float32)
    rgb = gastereo.colorize(disp)
    assert rgb.dtype == np.uint8 and rgb.shape == (1, 4, 3)
    assert rgb[0, 0].tolist() == [0, 0, 0]  # the scale starts black
    assert rgb[0, 2].tolist() == [255, 255, 255]  # and tops out white at the largest disparity
    assert rgb[0, 3].tolist() == [0, 0, 0]  # unknown is black
    assert rgb[0, 1].tolist() not in ([0, 0, 0], [255, 255, 255])
    assert gastereo.colorize(disp, max_disp=200.0)[0, 2].tolist() == rgb[0, 1].tolist()
