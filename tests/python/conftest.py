"""Shared fixtures of the posevote Python tests (run by ctest as `python_tests`, or by hand:
PYTHONPATH=build/python /usr/bin/python3 -m pytest tests/python)."""
import os
import pathlib

import numpy as np
import pytest

import posevote

SOURCE_DIR = pathlib.Path(os.environ.get("POSEVOTE_SOURCE_DIR", pathlib.Path(__file__).resolve().parents[2]))


def posevote_bin():
    """The posevote executable: ctest sets POSEVOTE_BIN; by hand, that of the build tree the module comes from."""
    default = pathlib.Path(posevote._posevote.__file__).resolve().parents[2] / "bin" / "posevote"
    return os.environ.get("POSEVOTE_BIN", str(default))


def make_votes(num_fields=9, num_points=2000, seed=0, noise=0.0, dtype=np.float32):
    """Keypoints, points around them and exact (or noisy) offsets = point − keypoint."""
    rng = np.random.default_rng(seed)
    keypoints = rng.uniform(-0.05, 0.05, size=(num_fields, 3)) + [0.0, 0.0, 0.8]
    points = rng.uniform(-0.1, 0.1, size=(num_points, 3)) + [0.0, 0.0, 0.8]
    offsets = points[None, :, :] - keypoints[:, None, :]
    if noise > 0:
        offsets = offsets + rng.normal(scale=noise, size=offsets.shape)
    confidences = rng.uniform(0.2, 1.0, size=(num_fields, num_points))
    return (keypoints, points.astype(dtype), offsets.astype(dtype), confidences.astype(dtype))


@pytest.fixture(scope="session")
def synthetic_objects():
    return posevote.ObjectSet.synthetic(4)


@pytest.fixture(scope="session")
def synthetic_frame(synthetic_objects):
    return posevote.render_synthetic_frame(synthetic_objects, 7, width=160, height=120)


@pytest.fixture(scope="session")
def oracle_pipeline():
    return posevote.Pipeline.from_yaml(
        str(SOURCE_DIR / "configs" / "oracle.yaml"),
        ["predictor.params.angular_noise_deg=0", "predictor.params.outlier_fraction=0",
         "preprocess.num_points=2048"])


@pytest.fixture(scope="session")
def synthetic_split(tmp_path_factory):
    root = tmp_path_factory.mktemp("synth")
    posevote.synth(str(root), scenes=1, frames=3, seed=11, width=160, height=120)
    return root
