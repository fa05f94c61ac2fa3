"""Bad input raises the exception a Python user expects, with the command's message."""

import numpy as np
import pytest

import gastereo


def test_a_missing_image_is_file_not_found(pair_files, tmp_path):
    missing = tmp_path / "nope.png"
    with pytest.raises(FileNotFoundError, match="nope.png: no such file"):
        gastereo.infer(missing, pair_files[1], device="cpu")


def test_a_file_that_is_not_an_image_names_it(pair_files, tmp_path):
    junk = tmp_path / "junk.png"
    junk.write_bytes(b"not a png")
    with pytest.raises(ValueError, match="junk.png: not a readable image"):
        gastereo.infer(pair_files[0], junk, device="cpu")


def test_views_of_two_sizes_name_both(pair):
    with pytest.raises(ValueError, match="left image is 112×48 but right image is 111×48"):
        gastereo.infer(pair[0], pair[1][:, 1:], device="cpu")


@pytest.mark.parametrize(
    "bad, message",
    [
        (np.zeros((48, 112, 3), dtype=np.int64), "right: an array of int64 is not an image"),
        (np.zeros((48, 112, 5), dtype=np.uint8), r"right: an array of shape \[48, 112, 5\] is not an image"),
        (np.zeros((2, 48, 112, 3), dtype=np.uint8), "is not an image"),
        (np.zeros((0, 112, 3), dtype=np.uint8), "right: an image of 112×0 pixels is empty"),
        (np.full((48, 112, 3), 300.0, dtype=np.float32), "right: the value 300 is outside 0–255"),
        (np.full((48, 112, 3), -0.5, dtype=np.float32), r"right: the value -0.5 is outside \[0, 1\]"),
        (np.full((48, 112, 3), np.nan, dtype=np.float32), r"right: the value NaN is outside \[0, 1\]"),
        (12, "right: int is neither an image file's path nor a numpy array"),
    ],
)
def test_a_bad_array_is_a_value_error_naming_the_view(pair, bad, message):
    with pytest.raises(ValueError, match=message):
        gastereo.infer(pair[0], bad, device="cpu")


def test_bad_settings_are_value_errors(pair):
    with pytest.raises(ValueError, match='device "tpu": one of auto, gpu, cpu, ref'):
        gastereo.infer(*pair, device="tpu")
    with pytest.raises(ValueError, match="scale -1: a factor above 0"):
        gastereo.infer(*pair, scale=-1.0)
    with pytest.raises(OverflowError):
        gastereo.infer(*pair, max_disp=-4)


def test_missing_or_bad_weights(tmp_path, pair):
    with pytest.raises(FileNotFoundError, match="none.safetensors: no such file"):
        gastereo.Model(tmp_path / "none.safetensors")
    junk = tmp_path / "junk.safetensors"
    junk.write_bytes(b"\x08\x00\x00\x00\x00\x00\x00\x00{}      ")
    with pytest.raises(ValueError, match="junk.safetensors"):
        gastereo.infer(*pair, model=junk, device="cpu")


def test_disparity_files_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="none.pfm: no such file"):
        gastereo.read_disparity(tmp_path / "none.pfm")
    with pytest.raises(ValueError, match="unknown disparity format"):
        gastereo.write_disparity(tmp_path / "d.tiff", np.zeros((4, 5), np.float32))
    with pytest.raises(ValueError, match="a disparity map is a 2-D float32 or float64 array, not an array of uint8"):
        gastereo.write_disparity(tmp_path / "d.pfm", np.zeros((4, 5), np.uint8))
    with pytest.raises(ValueError, match=r"shaped \(4, 5, 3\)"):
        gastereo.colorize(np.zeros((4, 5, 3), np.float32))
    with pytest.raises(ValueError, match="write_disparity .*d.pfm: no such folder"):
        gastereo.write_disparity(tmp_path / "no" / "folder" / "d.pfm", np.zeros((4, 5), np.float32))
