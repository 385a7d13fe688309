"""The committed default model: its header is current, and the C decision equals onnxruntime.

The C decision (firmware/lib/floorclass/svm.c) is compiled on the host with
strict warnings and run on the default model's generated header, on feature
vectors of a simulated drive over each of the six floors and on 10,000 random
points in the model's feature range (the scaler's mean +- 3 standard
deviations); its labels must equal onnxruntime's (see tests/oracles.py for
the margin policy; the host build's pair scores are onnxruntime's to the bit).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import onnx
import pytest

from cbuild import HAVE_GCC, HAVE_SIMAVR, N_AVR_POINTS, svm_classify_avr, svm_classify_host
from floorcal.classify.cexport import header_from_onnx
from floorcal.classify.dataset import load_dataset
from floorcal.classify.onnx_model import OnnxFloorClassifier
from floorcal.classify.svm_params import read_svm_params
from floorcal.log.mcap_io import write_session
from floorcal.sim import MATERIAL_NAMES, SimConfig, simulate, single_floor_world
from oracles import (
    MARGIN_EPS,
    MAX_NEAR_FRACTION,
    near_boundary,
    ort_labels_and_scores,
    pair_scale,
)

ROOT = Path(__file__).resolve().parents[1]
MODEL = ROOT / "models" / "floor6.onnx"
HEADER = ROOT / "models" / "floor6.h"

pytestmark = pytest.mark.skipif(not HAVE_GCC, reason="gcc not installed")


def test_committed_header_is_generated_from_the_committed_model() -> None:
    assert HEADER.read_text(encoding="utf-8") == header_from_onnx(MODEL, "floor6"), (
        "models/floor6.h is stale: floorcal export models/floor6.onnx --force"
    )


@pytest.fixture(scope="module")
def drive_vectors(tmp_path_factory: pytest.TempPathFactory) -> np.ndarray:
    """Feature vectors of a 60 s simulated drive on each of the six floors."""
    model = OnnxFloorClassifier(MODEL)
    folder = tmp_path_factory.mktemp("floors")
    paths = []
    for k, material in enumerate(MATERIAL_NAMES):
        config = SimConfig.default()
        config.duration = 60.0
        config.world = single_floor_world(config.world, material)
        path = folder / f"{material}.mcap"
        write_session(path, simulate(config, seed=100 + k))
        paths.append(path)
    data = load_dataset(paths, list(MATERIAL_NAMES), window=model.window, step=model.step)
    return model.feature_vectors(data.rgbc)


def _default_model_points(drive_vectors: np.ndarray) -> tuple[onnx.ModelProto, np.ndarray]:
    """The drive's vectors plus 10,000 random points (scaler mean +- 3 std), float32."""
    model = onnx.load(MODEL)
    params = read_svm_params(model)
    rng = np.random.default_rng(1)
    mean = params.scaler_offset.astype(np.float64)
    std = 1.0 / params.scaler_scale.astype(np.float64)
    random = rng.uniform(mean - 3 * std, mean + 3 * std, (10_000, params.n_features))
    return model, np.concatenate([drive_vectors, random]).astype(np.float32)


def test_c_labels_equal_onnxruntime_on_a_drive_and_random_points(
    drive_vectors: np.ndarray, tmp_path: Path
) -> None:
    model, x = _default_model_points(drive_vectors)
    params = read_svm_params(model)
    labels, scores = ort_labels_and_scores(model, x)
    index, sums = svm_classify_host(
        HEADER.read_text(encoding="utf-8"), x, tmp_path, float_acc=False
    )
    # The model's label output is the class id (position in floorcal.labels).
    names = params.class_ids if labels.dtype.kind in "iu" else params.labels
    assert np.array_equal(np.array(names)[index], labels)
    assert np.array_equal(sums.astype(np.float32), scores)
    assert len(drive_vectors) >= 6 * 5  # every floor contributed vectors


def test_export_command_writes_the_header_and_keeps_an_existing_one(tmp_path: Path) -> None:
    from floorcal.cli.main import main

    out = tmp_path / "floor6.h"
    assert main(["export", str(MODEL), "--out", str(out), "--no-size-check"]) == 0
    assert out.read_text(encoding="utf-8") == HEADER.read_text(encoding="utf-8")
    out.write_text("mine")
    assert main(["export", str(MODEL), "--out", str(out), "--no-size-check"]) == 1
    assert out.read_text() == "mine"


def _check_float_build(
    model: onnx.ModelProto, x: np.ndarray, index: np.ndarray, sums: np.ndarray
) -> None:
    """Float arithmetic may relabel only points within MARGIN_EPS of a tie; those are few."""
    params = read_svm_params(model)
    labels, scores = ort_labels_and_scores(model, x)
    scale = pair_scale(model, x)
    near = near_boundary(scores, scale)
    names = params.class_ids if labels.dtype.kind in "iu" else params.labels
    differ = np.array(names)[index] != labels
    assert not (differ & ~near).any()
    assert np.all(np.abs(sums.astype(np.float64) - scores) <= MARGIN_EPS * scale)
    assert near.sum() <= MAX_NEAR_FRACTION * len(x)  # the tie rule keeps the model tame


def test_float_accumulator_agrees_except_at_ties(drive_vectors: np.ndarray, tmp_path: Path) -> None:
    model, x = _default_model_points(drive_vectors)
    index, sums = svm_classify_host(HEADER.read_text(encoding="utf-8"), x, tmp_path, float_acc=True)
    _check_float_build(model, x, index, sums)


@pytest.mark.skipif(not HAVE_SIMAVR, reason="avr-gcc or simavr not installed")
def test_avr_build_of_the_default_model_in_simavr(
    drive_vectors: np.ndarray, tmp_path: Path
) -> None:
    model, x = _default_model_points(drive_vectors)
    pick = np.random.default_rng(2).choice(len(x), N_AVR_POINTS, replace=False)
    x = x[np.sort(pick)]
    index, sums = svm_classify_avr(HEADER.read_text(encoding="utf-8"), x, tmp_path)
    _check_float_build(model, x, index, sums)
