"""The floor classifier as ONNX: export with skl2onnx, load and run with onnxruntime.

The graph is what skl2onnx makes of ``Pipeline(StandardScaler(), SVC(kernel="rbf"))``
with ``zipmap=False``: an ``ai.onnx.ml`` Scaler, an ``ai.onnx.ml`` SVMClassifier
(one-vs-one votes; its ``label`` output, int64, is the class id) and standard
operators computing the per-class scores (output ``probabilities``). Input
``features``: float32 ``(n, d)``, the vectors of :mod:`floorcal.classify.features`.

The model's ``metadata_props`` say what the graph does not (the firmware export,
:mod:`floorcal.classify.cexport`, reads the same keys):

``floorcal.labels``         JSON list of floor names; position k is class id k
``floorcal.features``       feature definition, e.g. ``"rgb/clear+clear"``
``floorcal.median_window``  median window the training data was filtered with
``floorcal.downsample_step`` down-sampling step
``floorcal.training``       JSON summary: C, gamma, CV accuracy, support vectors,
                            vectors per class, feature range, sources, validation
"""

from __future__ import annotations

import hashlib
import json
import os
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import onnx

from floorcal.atomic import write_bytes
from floorcal.classify.cexport import (
    META_DOWNSAMPLE_STEP,
    META_FEATURES,
    META_LABELS,
    META_MEDIAN_WINDOW,
)
from floorcal.classify.features import FEATURE_SETS, feature_count, features
from floorcal.classify.preprocess import PreprocessError, n_outputs
from floorcal.classify.train import FloorClassifierTrainer
from floorcal.errors import FloorcalError, os_reason

META_TRAINING = "floorcal.training"
INPUT_NAME = "features"
LABEL_OUTPUT = "label"
RANDOM_POINTS = 10_000


class ModelError(FloorcalError):
    """An ONNX file that is not a usable floorcal floor model; the message names it."""


# ---------------------------------------------------------------- export


def to_onnx(
    trainer: FloorClassifierTrainer, name: str, training: dict[str, Any] | None = None
) -> onnx.ModelProto:
    """The fitted trainer's pipeline as an ONNX model with floorcal metadata."""
    from skl2onnx import convert_sklearn
    from skl2onnx.common.data_types import FloatTensorType
    from sklearn.svm import SVC

    trainer.check_fitted()
    d = feature_count(trainer.features)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", category=FutureWarning)  # skl2onnx reads probA_
        model = convert_sklearn(
            trainer.pipeline_,
            name=name,
            initial_types=[(INPUT_NAME, FloatTensorType([None, d]))],
            options={SVC: {"zipmap": False}},
        )
    model.doc_string = (
        f"floorcal floor classifier {name!r}: RBF SVM over {trainer.features} features of the "
        f"TCS230 colour sensor, classes {', '.join(trainer.labels_)}"
    )
    meta = {
        META_LABELS: json.dumps(list(trainer.labels_)),
        META_FEATURES: trainer.features,
        META_MEDIAN_WINDOW: str(int(trainer.window)),
        META_DOWNSAMPLE_STEP: str(int(trainer.step)),
        META_TRAINING: json.dumps(training if training is not None else trainer.summary()),
    }
    del model.metadata_props[:]
    for key, value in meta.items():
        entry = model.metadata_props.add()
        entry.key, entry.value = key, value
    onnx.checker.check_model(model)
    return model


def save_onnx(model: onnx.ModelProto, path: str | os.PathLike[str]) -> Path:
    """Write ``model`` to ``path`` atomically (parent folders are created)."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write_bytes(path, model.SerializeToString())
    except OSError as err:
        raise ModelError(f"Could not write model {path}: {err.strerror or err}") from None
    return path


def save_model(
    trainer: FloorClassifierTrainer,
    path: str | os.PathLike[str],
    training: dict[str, Any] | None = None,
) -> Path:
    """Export the fitted trainer to ``path`` (``models/<name>.onnx``; name = file stem)."""
    path = Path(path)
    return save_onnx(to_onnx(trainer, path.stem, training), path)


# ---------------------------------------------------------------- loading and running


class OnnxFloorClassifier:
    """A floor model (ONNX file) run with onnxruntime.

    >>> model = OnnxFloorClassifier("models/floor6.onnx")
    >>> ids = model.predict(model.feature_vectors(filtered_rgbc))
    >>> model.labels[ids[0]]
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        where = f"model {self.path}"
        try:
            data = self.path.read_bytes()
        except OSError as err:
            raise ModelError(f"Could not read {where}: {os_reason(err)}") from None
        self.sha256 = hashlib.sha256(data).hexdigest()
        try:
            model = onnx.load_model_from_string(data)
        except Exception:  # protobuf raises DecodeError and others on bad bytes
            raise ModelError(f"{where} is not an ONNX model") from None
        if not model.graph.node:
            raise ModelError(f"{where} is not an ONNX model (no graph)")
        meta = {p.key: p.value for p in model.metadata_props}
        self.labels: list[str] = _labels(meta, where)
        self.features: str = meta.get(META_FEATURES, "")
        if self.features not in FEATURE_SETS:
            raise ModelError(
                f"{where} uses features {self.features!r}, unknown to this floorcal "
                f"(known: {', '.join(FEATURE_SETS)})"
            )
        self.window: int = _int_meta(meta, META_MEDIAN_WINDOW, where)
        self.step: int = _int_meta(meta, META_DOWNSAMPLE_STEP, where)
        try:
            n_outputs(0, self.window, self.step)
        except PreprocessError as err:
            raise ModelError(f"{where}: {err}") from None
        try:
            self.training: dict[str, Any] = json.loads(meta.get(META_TRAINING, "{}"))
        except json.JSONDecodeError:
            raise ModelError(f"{where}: metadata {META_TRAINING} is not valid JSON") from None
        self.n_features = _input_width(model, where)
        expected = feature_count(self.features)
        if self.n_features != expected:
            raise ModelError(
                f"{where}: features {self.features!r} give {expected} inputs but the model "
                f"takes {self.n_features}"
            )
        _check_classes(model, len(self.labels), where)
        self.name = model.graph.name or self.path.stem
        import onnxruntime as ort

        try:
            self._session = ort.InferenceSession(data, providers=["CPUExecutionProvider"])
        except Exception as err:  # onnxruntime raises its own exception types
            raise ModelError(f"{where}: onnxruntime cannot load it ({err})") from None
        outputs = [o.name for o in self._session.get_outputs()]
        if LABEL_OUTPUT not in outputs:
            raise ModelError(f"{where} has no {LABEL_OUTPUT!r} output (outputs: {outputs})")

    def feature_vectors(self, rgbc_filtered: np.ndarray) -> np.ndarray:
        """The model inputs of filtered channels ``(n, 4)`` (red, green, blue, clear)."""
        return features(rgbc_filtered, self.features)

    def predict(self, feature_vectors: np.ndarray) -> np.ndarray:
        """Class ids (int64, positions in :attr:`labels`) of ``(n, d)`` feature vectors."""
        x = np.ascontiguousarray(feature_vectors, dtype=np.float32)
        if x.ndim != 2 or x.shape[1] != self.n_features:
            raise ModelError(
                f"model {self.path} takes (n, {self.n_features}) {self.features} feature "
                f"vectors, got shape {x.shape}"
            )
        if len(x) == 0:
            return np.empty(0, dtype=np.int64)
        (ids,) = self._session.run([LABEL_OUTPUT], {INPUT_NAME: x})
        return np.asarray(ids, dtype=np.int64).reshape(-1)

    def predict_labels(self, feature_vectors: np.ndarray) -> np.ndarray:
        """Floor names of ``(n, d)`` feature vectors."""
        return np.array(self.labels)[self.predict(feature_vectors)]


def _labels(meta: dict[str, str], where: str) -> list[str]:
    if META_LABELS not in meta:
        raise ModelError(f"{where} is not a floorcal floor model: no {META_LABELS} metadata")
    try:
        labels = json.loads(meta[META_LABELS])
    except json.JSONDecodeError:
        raise ModelError(f"{where}: metadata {META_LABELS} is not valid JSON") from None
    if (
        not isinstance(labels, list)
        or len(labels) < 2
        or not all(isinstance(v, str) and v for v in labels)
        or len(set(labels)) != len(labels)
    ):
        raise ModelError(f"{where}: metadata {META_LABELS} must list two or more distinct names")
    return labels


def _int_meta(meta: dict[str, str], key: str, where: str) -> int:
    text = meta.get(key)
    if text is None:
        raise ModelError(f"{where} has no {key} metadata")
    try:
        return int(text)
    except ValueError:
        raise ModelError(f"{where}: metadata {key} must be an integer, got {text!r}") from None


def _input_width(model: onnx.ModelProto, where: str) -> int:
    inputs = [
        i for i in model.graph.input if i.name not in {t.name for t in model.graph.initializer}
    ]
    if len(inputs) != 1 or inputs[0].name != INPUT_NAME:
        raise ModelError(f"{where} must have one input {INPUT_NAME!r}")
    tensor = inputs[0].type.tensor_type
    dims = tensor.shape.dim
    if tensor.elem_type != onnx.TensorProto.FLOAT or len(dims) != 2 or not dims[1].dim_value:
        raise ModelError(f"{where}: input {INPUT_NAME!r} must be float32 (n, d) with a fixed d")
    return int(dims[1].dim_value)


def _check_classes(model: onnx.ModelProto, n_labels: int, where: str) -> None:
    nodes = [n for n in model.graph.node if n.op_type == "SVMClassifier"]
    if len(nodes) != 1:
        raise ModelError(f"{where} has no SVMClassifier (not a floorcal floor model)")
    attrs = {a.name: onnx.helper.get_attribute_value(a) for a in nodes[0].attribute}
    ids = list(attrs.get("classlabels_ints", []))
    if not ids or any(not 0 <= i < n_labels for i in ids):
        raise ModelError(
            f"{where}: the SVM's class ids {ids} do not index its {n_labels} {META_LABELS}"
        )


# ---------------------------------------------------------------- agreement check


@dataclass
class Agreement:
    """Where onnxruntime's class ids differ from scikit-learn's."""

    validation_points: int
    validation_mismatches: int
    random_points: int
    random_mismatches: int

    @property
    def identical(self) -> bool:
        return self.validation_mismatches == 0 and self.random_mismatches == 0

    def summary(self) -> str:
        return (
            f"onnxruntime vs scikit-learn: {self.validation_mismatches} of "
            f"{self.validation_points} validation vectors and {self.random_mismatches} of "
            f"{self.random_points} random points differ"
        )


def random_points(
    low: np.ndarray, high: np.ndarray, count: int = RANDOM_POINTS, seed: int = 0
) -> np.ndarray:
    """``count`` float32 points uniform in the box [low, high] (the training feature range)."""
    rng = np.random.default_rng(seed)
    low, high = np.asarray(low, float), np.asarray(high, float)
    return rng.uniform(low, high, size=(count, len(low))).astype(np.float32)


def check_agreement(
    trainer: FloorClassifierTrainer,
    model: OnnxFloorClassifier,
    validation_features: np.ndarray | None = None,
    count: int = RANDOM_POINTS,
    seed: int | None = None,
) -> Agreement:
    """Compare the two on the validation vectors and on random points in the feature range.

    The points are uniform in the box of the training features, drawn with ``seed``
    (default: the trainer's).
    """
    trainer.check_fitted()
    seed = trainer.seed if seed is None else seed
    val = (
        np.empty((0, model.n_features), np.float32)
        if validation_features is None
        else np.asarray(validation_features, np.float32)
    )
    rand = random_points(trainer.feature_min_, trainer.feature_max_, count, seed)

    def mismatches(x: np.ndarray) -> int:
        if len(x) == 0:
            return 0
        return int(np.sum(trainer.pipeline_.predict(x) != model.predict(x)))

    return Agreement(len(val), mismatches(val), len(rand), mismatches(rand))
