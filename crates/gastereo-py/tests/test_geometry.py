"""Depth, point clouds and colour maps, checked against numpy's own computation: the PLY read back
with numpy, from the package and from the command."""

import subprocess

import numpy as np
import pytest

import gastereo

PLY_POINT = np.dtype([("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("r", "u1"), ("g", "u1"), ("b", "u1")])


def read_ply(path):
    data = path.read_bytes()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    header = data[:end].decode("ascii").splitlines()
    assert header[:2] == ["ply", "format binary_little_endian 1.0"]
    count = int(next(l for l in header if l.startswith("element vertex")).split()[-1])
    assert len(data) - end == count * PLY_POINT.itemsize
    return np.frombuffer(data[end:], dtype=PLY_POINT)


def expected_points(disp, left, focal, baseline, doffs):
    """Every pixel with a depth, row by row: camera coordinates about the image centre, colours."""
    h, w = disp.shape
    z = focal * baseline / (disp.astype(np.float64) + doffs)
    keep = np.isfinite(disp) & (disp.astype(np.float64) + doffs > 0)
    v, u = np.mgrid[0:h, 0:w]
    x = (u - (w - 1) / 2) * z / focal
    y = (v - (h - 1) / 2) * z / focal
    return np.stack([x[keep], y[keep], z[keep]], 1), left[keep]


def test_depth_is_focal_times_baseline_over_disparity_plus_doffs():
    disp = np.array([[10.0, 0.0, -3.0], [np.nan, 2.5, 40.0]], np.float32)
    z = gastereo.depth(disp, focal=700.0, baseline=0.5, doffs=1.0)
    want = 700.0 * 0.5 / (disp.astype(np.float64) + 1.0)
    want[~(disp + 1.0 > 0)] = np.inf
    assert z.dtype == np.float32
    np.testing.assert_allclose(z, want, rtol=1e-6)
    assert np.isinf(z[0, 2]) and np.isinf(z[1, 0])


def test_depth_reads_middlebury_and_kitti_calibrations(tmp_path):
    disp = np.full((2, 2), 20.0, np.float32)
    middlebury = tmp_path / "calib.txt"
    middlebury.write_text("cam0=[1000 0 10; 0 1000 8; 0 0 1]\ncam1=[1000 0 12; 0 1000 8; 0 0 1]\ndoffs=2\nbaseline=100\n")
    np.testing.assert_allclose(gastereo.depth(disp, calib=middlebury), 1000 * 100 / 22, rtol=1e-6)
    kitti = tmp_path / "calib_cam_to_cam.txt"
    kitti.write_text("P_rect_02: 700 0 600 0 0 700 180 0 0 0 1 0\nP_rect_03: 700 0 600 -350 0 700 180 0 0 0 1 0\n")
    np.testing.assert_allclose(gastereo.depth(disp, calib=kitti), 700 * 0.5 / 20, rtol=1e-6)


def test_depth_and_write_ply_say_what_is_missing(tmp_path):
    disp = np.ones((2, 2), np.float32)
    with pytest.raises(ValueError, match="depth\\(\\) needs the calibration"):
        gastereo.depth(disp)
    with pytest.raises(ValueError, match="needs the baseline too"):
        gastereo.depth(disp, focal=500.0)
    with pytest.raises(ValueError, match="--baseline -1"):
        gastereo.depth(disp, focal=500.0, baseline=-1.0)
    with pytest.raises(FileNotFoundError, match="nope.txt"):
        gastereo.depth(disp, calib=tmp_path / "nope.txt")
    left = np.zeros((2, 2, 3), np.uint8)
    with pytest.raises(ValueError, match="no/such"):
        gastereo.write_ply(tmp_path / "no" / "such" / "c.ply", disp, left, focal=1.0, baseline=1.0)


def test_write_ply_holds_each_pixel_with_a_depth_and_its_colour(tmp_path):
    rng = np.random.default_rng(3)
    disp = rng.uniform(-2, 30, size=(9, 13)).astype(np.float32)
    disp[4, 5] = np.nan
    left = rng.integers(0, 256, size=(9, 13, 3), dtype=np.uint8)
    n = gastereo.write_ply(tmp_path / "c.ply", disp, left, focal=400.0, baseline=0.3, doffs=1.5)
    points = read_ply(tmp_path / "c.ply")
    xyz, rgb = expected_points(disp, left, 400.0, 0.3, 1.5)
    assert n == len(points) == len(xyz) < disp.size
    np.testing.assert_allclose(np.stack([points["x"], points["y"], points["z"]], 1), xyz, rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(np.stack([points["r"], points["g"], points["b"]], 1), rgb)


def test_the_commands_point_cloud_matches_its_disparity(cli, pair_files, pair, tmp_path):
    left, right = pair_files
    cloud = tmp_path / "c.ply"
    disp = cli(left, right, tmp_path / "d.npy", "--points", str(cloud), "--focal", "300", "--baseline", "120")
    points = read_ply(cloud)
    xyz, rgb = expected_points(disp, pair[0], 300.0, 120.0, 0.0)
    assert len(points) == len(xyz) > 0.9 * disp.size
    np.testing.assert_allclose(np.stack([points["x"], points["y"], points["z"]], 1), xyz, rtol=1e-5, atol=1e-4)
    np.testing.assert_array_equal(np.stack([points["r"], points["g"], points["b"]], 1), rgb)
    assert "in the unit of --baseline" in subprocess.run(
        [cli.command, "infer", str(left), str(right), "-o", str(tmp_path / "e.npy"), "--depth", str(tmp_path / "z.npy"),
         "--focal", "300", "--baseline", "120"], capture_output=True, text=True, check=True).stderr
    np.testing.assert_allclose(np.load(tmp_path / "z.npy"), 300 * 120 / np.load(tmp_path / "e.npy").astype(np.float64), rtol=1e-5)


def test_colorize_takes_a_colour_map_and_a_range():
    disp = np.array([[0.0, 5.0, 10.0]], np.float32)
    gray = gastereo.colorize(disp, colormap="gray", range=(0.0, 10.0))
    np.testing.assert_array_equal(gray[0, :, 0], [0, 128, 255])
    assert gastereo.colorize(disp, colormap="turbo").shape == (1, 3, 3)
    with pytest.raises(ValueError, match="kitti, turbo, magma, gray"):
        gastereo.colorize(disp, colormap="jet")
    with pytest.raises(ValueError, match="LO < HI"):
        gastereo.colorize(disp, range=(5.0, 1.0))
