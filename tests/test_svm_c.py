"""The firmware's C SVM decision against onnxruntime, and the ATmega328P size check.

A small RBF SVC pipeline on synthetic three-feature data with six classes is
exported with skl2onnx; the C header is generated from the ONNX file; the C
decision is compiled on the host with strict warnings and compared with
onnxruntime on the training/validation points and on 10,000 random points.

Margin: only points near a class boundary (oracles.near_boundary, within
oracles.MARGIN_EPS of the pair scores' scale) may be labelled differently by
arithmetic that is not onnxruntime's own (the float accumulator, avr-libc's
expf); the host build with the default double accumulator must match
onnxruntime's labels and pair scores bit for bit. The C drivers are
tests/c/svm_host.c and svm_avr.c (run by tests/cbuild.py).
"""

from __future__ import annotations

import copy
import hashlib
import json
import re
from dataclasses import dataclass
from itertools import pairwise
from pathlib import Path

import numpy as np
import onnx
import pytest
from skl2onnx import to_onnx
from sklearn.pipeline import Pipeline
from sklearn.preprocessing import StandardScaler
from sklearn.svm import SVC

from cbuild import (
    FIRMWARE,
    HAVE_AVR,
    HAVE_GCC,
    HAVE_SIMAVR,
    N_AVR_POINTS,
    svm_classify_avr,
    svm_classify_host,
)
from floorcal.classify import avr_size, metadata
from floorcal.classify.avr_size import (
    ModelSizes,
    ModelTooLargeError,
    ToolchainMissingError,
    check_fits_atmega328p,
)
from floorcal.classify.cexport import header_from_onnx
from floorcal.classify.svm_params import ExportError, read_svm_params
from oracles import (
    FLOORS,
    MARGIN_EPS,
    MAX_NEAR_FRACTION,
    near_boundary,
    ort_labels_and_scores,
    pair_scale,
    with_metadata,
)

N_RANDOM = 10_000

pytestmark = pytest.mark.skipif(not HAVE_GCC, reason="gcc not installed")


@dataclass
class Exported:
    onnx_path: Path
    model: onnx.ModelProto
    header: str
    x_val: np.ndarray
    x_random: np.ndarray
    labels: list[str]  # SVMClassifier class order


def _synthetic(rng: np.random.Generator, n_per_class: int) -> tuple[np.ndarray, np.ndarray]:
    """Six overlapping clusters in a TCS230-like count range (two dark carpets close)."""
    centers = np.array(
        [
            [900, 800, 700],
            [2600, 2500, 2200],
            [1000, 850, 800],
            [3400, 3300, 3300],
            [1500, 1200, 900],
            [700, 900, 1900],
        ],
        dtype=float,
    )
    x = np.concatenate([c + rng.normal(scale=120, size=(n_per_class, 3)) for c in centers])
    y = np.repeat(FLOORS, n_per_class)
    return x.astype(np.float32), y


@pytest.fixture(scope="module")
def exported(tmp_path_factory: pytest.TempPathFactory) -> Exported:
    rng = np.random.default_rng(7)
    x_train, y_train = _synthetic(rng, 120)
    x_val, _ = _synthetic(rng, 60)
    pipe = Pipeline([("scale", StandardScaler()), ("svc", SVC(kernel="rbf", C=10.0, gamma=1.0))])
    pipe.fit(x_train, y_train)
    model = to_onnx(pipe, x_train[:1], options={SVC: {"zipmap": False}})
    with_metadata(model, FLOORS)
    path = tmp_path_factory.mktemp("svm") / "test_model.onnx"
    path.write_bytes(model.SerializeToString())
    lo, hi = x_train.min(axis=0), x_train.max(axis=0)
    x_random = rng.uniform(lo, hi, size=(N_RANDOM, 3)).astype(np.float32)
    return Exported(
        onnx_path=path,
        model=model,
        header=header_from_onnx(path, "test_model"),
        x_val=np.concatenate([x_train, x_val]),
        x_random=x_random,
        labels=[str(c) for c in pipe.classes_],
    )


# ---- the header ---------------------------------------------------------------
def test_header_records_model_metadata(exported: Exported) -> None:
    h = exported.header
    digest = hashlib.sha256(exported.onnx_path.read_bytes()).hexdigest()
    assert f'#define FC_MODEL_SHA256 "{digest}"' in h
    assert f"#define FC_MODEL_HASH32 0x{digest[:8].upper()}UL" in h
    assert "#define FC_MODEL_MEDIAN_WINDOW 25u" in h
    assert "#define FC_MODEL_DOWNSAMPLE_STEP 80u" in h
    assert '#define FC_MODEL_FEATURES "rgb"' in h
    assert "#define FC_MODEL_N_CLASSES 6u" in h
    for name in FLOORS:
        assert f'= "{name}";' in h
    ids = re.search(r"_class_ids\[FC_MODEL_N_CLASSES\] FC_PROGMEM = \{([^}]*)\}", h)
    assert ids is not None
    assert [int(v) for v in ids.group(1).split(",")] == [FLOORS.index(c) for c in exported.labels]
    p = read_svm_params(exported.onnx_path)
    assert p.labels == tuple(exported.labels)
    assert 100 <= p.n_vectors <= 400


def test_header_floats_are_exact(exported: Exported) -> None:
    p = read_svm_params(exported.model)
    body = exported.header.split("_support_vectors[", 1)[1].split("};", 1)[0]
    values = np.array(re.findall(r"(-?\d\.\d*e[+-]\d+)f", body), dtype=np.float32)
    assert np.array_equal(values, p.support_vectors.ravel())


# ---- C decision = onnxruntime -------------------------------------------------
def test_c_matches_onnxruntime_on_validation_points(exported: Exported, tmp_path: Path) -> None:
    labels, scores = ort_labels_and_scores(exported.model, exported.x_val)
    index, sums = svm_classify_host(exported.header, exported.x_val, tmp_path, float_acc=False)
    assert list(np.array(exported.labels)[index]) == list(labels)
    # Same arithmetic as onnxruntime: pair scores equal to the last bit.
    assert np.array_equal(sums.astype(np.float32), scores)


def test_c_matches_onnxruntime_on_random_points(exported: Exported, tmp_path: Path) -> None:
    x = exported.x_random
    labels, scores = ort_labels_and_scores(exported.model, x)
    scale = pair_scale(exported.model, x)
    near = near_boundary(scores, scale)
    assert near.sum() <= MAX_NEAR_FRACTION * len(x), f"{near.sum()} points near a boundary"

    index, sums = svm_classify_host(exported.header, x, tmp_path, float_acc=False)
    assert np.array_equal(np.array(exported.labels)[index], labels)
    assert np.array_equal(sums.astype(np.float32), scores)

    # The firmware's float accumulator: differences only at near points.
    index_f, sums_f = svm_classify_host(exported.header, x, tmp_path, float_acc=True)
    differ = np.array(exported.labels)[index_f] != labels
    assert not (differ & ~near).any(), f"{(differ & ~near).sum()} mismatches away from boundaries"
    assert np.all(np.abs(sums_f - scores) <= MARGIN_EPS * scale)


@pytest.mark.parametrize(("n_classes", "int_labels"), [(2, False), (2, True), (4, True)])
def test_binary_and_integer_label_models(n_classes: int, int_labels: bool, tmp_path: Path) -> None:
    rng = np.random.default_rng(n_classes)
    centers = rng.uniform(0, 3, size=(n_classes, 3))
    x = np.concatenate([c + rng.normal(size=(80, 3)) for c in centers]).astype(np.float32)
    names = FLOORS[:n_classes]
    y = np.repeat(np.arange(n_classes) if int_labels else np.array(names), 80)
    pipe = Pipeline([("scale", StandardScaler()), ("svc", SVC(C=3.0, gamma=0.7))]).fit(x, y)
    model = with_metadata(to_onnx(pipe, x[:1], options={SVC: {"zipmap": False}}), names)
    header = header_from_onnx(model, "small")
    x_random = rng.uniform(x.min(axis=0), x.max(axis=0), size=(2000, 3)).astype(np.float32)
    labels, _ = ort_labels_and_scores(model, x_random)
    index, _ = svm_classify_host(header, x_random, tmp_path, float_acc=False)
    assert np.array_equal(pipe.classes_[index], labels)
    # Integer labels index floorcal.labels; string labels are in sklearn's sorted order.
    want = tuple(names) if int_labels else tuple(sorted(names))
    assert read_svm_params(model).labels == want


# ---- the real AVR build, run in simavr ------------------------------------------
@pytest.mark.skipif(not HAVE_SIMAVR, reason="avr-gcc or simavr not installed")
def test_avr_build_matches_onnxruntime_in_simavr(exported: Exported, tmp_path: Path) -> None:
    rng = np.random.default_rng(11)
    pick = rng.choice(len(exported.x_random), N_AVR_POINTS // 2, replace=False)
    pick_val = rng.choice(len(exported.x_val), N_AVR_POINTS // 2, replace=False)
    x = np.concatenate([exported.x_random[pick], exported.x_val[pick_val]])
    index, sums = svm_classify_avr(exported.header, x, tmp_path)

    labels, scores = ort_labels_and_scores(exported.model, x)
    scale = pair_scale(exported.model, x)
    near = near_boundary(scores, scale)
    differ = np.array(exported.labels)[index] != labels
    assert not (differ & ~near).any()
    assert np.all(np.abs(sums.astype(np.float64) - scores) <= MARGIN_EPS * scale)


# ---- ATmega328P size check ----------------------------------------------------
@pytest.mark.skipif(not HAVE_AVR, reason="avr-gcc not installed")
def test_small_model_fits_atmega328p(exported: Exported) -> None:
    report = check_fits_atmega328p(exported.header)
    assert report.fits
    assert 0 < report.model_flash < report.flash <= avr_size.FLASH_LIMIT == 32256
    assert report.ram <= report.ram_limit == 2048 - avr_size.STACK_RESERVE
    assert report.kernel_buffer == 15 * 4


def _huge(model: onnx.ModelProto, factor: int) -> onnx.ModelProto:
    """The same model with every support vector repeated `factor` times."""
    m = copy.deepcopy(model)
    svm = next(n for n in m.graph.node if n.op_type == "SVMClassifier")
    a = {att.name: att for att in svm.attribute}
    vpc = list(a["vectors_per_class"].ints)
    nv = sum(vpc)
    sv = np.array(a["support_vectors"].floats, dtype=np.float32).reshape(nv, -1)
    coef = np.array(a["coefficients"].floats, dtype=np.float32).reshape(-1, nv)
    starts = np.concatenate([[0], np.cumsum(vpc)])
    order = np.concatenate([np.tile(np.arange(s, e), factor) for s, e in pairwise(starts)])
    del a["vectors_per_class"].ints[:]
    a["vectors_per_class"].ints.extend([v * factor for v in vpc])
    del a["support_vectors"].floats[:]
    a["support_vectors"].floats.extend(sv[order].ravel().tolist())
    del a["coefficients"].floats[:]
    a["coefficients"].floats.extend((coef[:, order] / factor).ravel().tolist())
    return m


@pytest.mark.skipif(not HAVE_AVR, reason="avr-gcc not installed")
def test_huge_model_is_refused_with_one_line(exported: Exported) -> None:
    header = header_from_onnx(_huge(exported.model, 20), "huge")
    with pytest.raises(ModelTooLargeError) as err:
        check_fits_atmega328p(header)
    msg = str(err.value)
    assert "\n" not in msg
    assert "support vectors" in msg and "larger C" in msg and "32256" in msg


@pytest.mark.skipif(not HAVE_AVR, reason="avr-gcc not installed")
def test_model_just_over_flash_is_refused_after_building() -> None:
    # Parameters (~29 KB) below the flash, but not with the code: avr-gcc is run.
    with pytest.raises(ModelTooLargeError, match=r"flash \d+ B \(limit 32256 B"):
        check_fits_atmega328p(ModelSizes(n_classes=6, n_features=3, n_vectors=900))


def test_firmware_sources_are_found_through_the_package() -> None:
    import tomllib

    import floorcal

    package = Path(floorcal.__file__).resolve().parent
    found = avr_size.find_firmware()
    # The package's own path (a link in a checkout, a copy in a wheel), not the repository's.
    assert found == package / "firmware" / "lib" / "floorclass"
    for name in avr_size.FIRMWARE_SOURCES:
        assert (found / name).read_bytes() == (FIRMWARE / name).read_bytes()
    # ... and the wheel carries them: every file matches the package data.
    pyproject = tomllib.loads((package.parents[1] / "pyproject.toml").read_text())
    patterns = pyproject["tool"]["setuptools"]["package-data"]["floorcal"]
    shipped = {p.resolve() for pattern in patterns for p in package.glob(pattern)}
    assert {(found / name).resolve() for name in avr_size.FIRMWARE_SOURCES} <= shipped


def test_missing_firmware_sources_are_named(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(avr_size, "FIRMWARE_PACKAGE_DIR", ("firmware", "nowhere"))
    with pytest.raises(avr_size.SizeCheckError, match=r"no svm\.c, svm\.h, preprocess\.c") as err:
        avr_size.find_firmware()
    assert _one_line(err).startswith("the firmware sources are not installed")


def test_missing_avr_toolchain_is_named(
    exported: Exported, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(avr_size.shutil, "which", lambda tool: None)
    with pytest.raises(ToolchainMissingError, match="avr-gcc not found"):
        check_fits_atmega328p(exported.header)


# ---- refusals ------------------------------------------------------------------
def _without_meta(model: onnx.ModelProto, key: str) -> onnx.ModelProto:
    m = copy.deepcopy(model)
    keep = [(p.key, p.value) for p in m.metadata_props if p.key != key]
    del m.metadata_props[:]
    for k, v in keep:
        entry = m.metadata_props.add()
        entry.key, entry.value = k, v
    return m


def _one_line(err: pytest.ExceptionInfo) -> str:
    text = str(err.value)
    assert "\n" not in text and err.value.__cause__ is None
    assert err.value.__context__ is None or err.value.__suppress_context__  # raised from None
    return text


def test_missing_labels_are_refused(exported: Exported) -> None:
    with pytest.raises(ExportError, match=r"floorcal\.labels") as err:
        header_from_onnx(_without_meta(exported.model, metadata.META_LABELS), "x")
    assert "\n" not in str(err.value)


def test_missing_filter_metadata_is_refused(exported: Exported) -> None:
    # No defaults: a guessed window or step would filter unlike the training data.
    m = _without_meta(
        _without_meta(exported.model, metadata.META_MEDIAN_WINDOW), metadata.META_DOWNSAMPLE_STEP
    )
    with pytest.raises(ExportError) as err:
        read_svm_params(m)
    assert _one_line(err) == (
        "in-memory model is not a floorcal floor model: no floorcal.median_window, "
        "floorcal.downsample_step metadata (floorcal train writes it)"
    )


@pytest.mark.parametrize(
    ("features", "message"),
    [("hsv", "uses features 'hsv', unknown to this floorcal"),
     ("rgbc", "features 'rgbc' give 4 inputs but the model takes 3")],
)  # fmt: skip
def test_bad_features_metadata_is_refused(exported: Exported, features: str, message: str) -> None:
    m = copy.deepcopy(exported.model)
    next(p for p in m.metadata_props if p.key == metadata.META_FEATURES).value = features
    with pytest.raises(ExportError, match=message) as err:
        read_svm_params(m)
    assert _one_line(err).startswith("in-memory model")


def test_a_model_stripped_of_its_metadata_is_refused_by_export(
    exported: Exported, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from floorcal.cli.main import main

    stripped = copy.deepcopy(exported.model)
    del stripped.metadata_props[:]
    path = tmp_path / "stripped.onnx"
    path.write_bytes(stripped.SerializeToString())
    missing = (
        "no floorcal.labels, floorcal.features, floorcal.median_window, "
        "floorcal.downsample_step metadata (floorcal train writes it)"
    )
    with pytest.raises(ExportError) as err:
        header_from_onnx(path, "stripped")
    assert _one_line(err) == f"model {path} is not a floorcal floor model: {missing}"

    out = tmp_path / "stripped.h"
    assert main(["export", str(path), "--out", str(out), "--no-size-check"]) == 1
    assert capsys.readouterr().err == (
        f"floorcal export: error: model {path} is not a floorcal floor model: {missing}\n"
    )
    assert not out.exists()


def test_non_rbf_and_double_inputs_are_refused(exported: Exported) -> None:
    m = copy.deepcopy(exported.model)
    svm = next(n for n in m.graph.node if n.op_type == "SVMClassifier")
    next(a for a in svm.attribute if a.name == "kernel_type").s = b"POLY"
    with pytest.raises(ExportError, match="RBF"):
        read_svm_params(m)
    m = copy.deepcopy(exported.model)
    m.graph.input[0].type.tensor_type.elem_type = onnx.TensorProto.DOUBLE
    with pytest.raises(ExportError, match="float"):
        read_svm_params(m)
    m = _without_meta(exported.model, metadata.META_LABELS)
    entry = m.metadata_props.add()
    entry.key, entry.value = metadata.META_LABELS, json.dumps(FLOORS[:-1])
    with pytest.raises(ExportError, match=r"not in floorcal\.labels"):
        read_svm_params(m)
