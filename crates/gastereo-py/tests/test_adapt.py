"""gastereo.adapt: the command's self-supervised adaptation, returning the adapted model."""

import shutil

import numpy as np
import pytest

import gastereo


def pairs_folder(pair_files, root):
    """The small pair as left/ and right/ folders of one image each."""
    for side, path in zip(("left", "right"), pair_files):
        (root / side).mkdir(parents=True)
        shutil.copy(path, root / side / "a.png")
    return root


def test_adapt_returns_the_adapted_model_and_resumes(pair, pair_files, tmp_path):
    folder = pairs_folder(pair_files, tmp_path / "pairs")
    out = tmp_path / "adapted.safetensors"
    calls = []
    model = gastereo.adapt(folder, out, steps=2, device="cpu", progress=lambda *a: calls.append(a))
    assert [c[:2] for c in calls] == [(1, 2), (2, 2)]
    assert all(np.isfinite(c[2]) and c[2] > 0 for c in calls)
    assert isinstance(model, gastereo.Model) and out.exists()
    assert model.metadata["train.step"] == "2" and "pairs" in model.metadata["adapted"]
    # The starting model's range finding comes along.
    assert model.metadata["max_scale"] == "1.75"
    assert model.infer(*pair).shape == pair[0].shape[:2]
    resumed = gastereo.adapt(None, out, steps=3, resume=True, device="cpu")
    assert resumed.metadata["train.step"] == "3"


def test_adapt_stops_after_a_checkpoint_when_progress_raises(pair_files, tmp_path):
    folder = pairs_folder(pair_files, tmp_path / "pairs")
    out = tmp_path / "adapted.safetensors"

    def interrupt(step, steps, loss):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        gastereo.adapt(folder, out, steps=5, device="cpu", progress=interrupt)
    assert gastereo.Model(out, device="cpu").metadata["train.step"] == "1"


def test_adapt_refuses_a_folder_without_pairs(tmp_path):
    with pytest.raises(ValueError, match="holds no pairs"):
        gastereo.adapt(tmp_path, tmp_path / "adapted.safetensors")
    with pytest.raises(ValueError, match="resume"):
        gastereo.adapt(None, tmp_path / "adapted.safetensors")
