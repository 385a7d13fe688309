"""The classifier's pre-processing: Python semantics, streaming = batch, and C = Python.

The shared vectors in tests/data/preprocess_vectors.json are checked against
both implementations (the C through tests/c/preprocess_host.c). Regenerate them
(only when the definition changes) with
``PYTHONPATH=host .venv/bin/python tests/test_preprocess.py``.
"""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from cbuild import FIRMWARE, TEST_C, build_c
from floorcal.classify.preprocess import (
    DEFAULT_STEP,
    DEFAULT_WINDOW,
    PreprocessError,
    StreamingPreprocessor,
    check_parameters,
    downsample,
    median_filter,
    n_outputs,
    preprocess,
)
from floorcal.errors import FloorcalError

ROOT = Path(__file__).resolve().parents[1]
VECTORS = ROOT / "tests" / "data" / "preprocess_vectors.json"
UINT32_MAX = 2**32 - 1
C_MAX_WINDOW = 25  # FLOORCLASS_MAX_WINDOW's default in preprocess.h


def naive_preprocess(x: list[int], window: int, step: int) -> list[int]:
    """Reference from the definition: output j = median of x[j*step : j*step + window]."""
    out = []
    start = 0
    while start + window <= len(x):
        out.append(sorted(x[start : start + window])[window // 2])
        start += step
    return out


# ---- Python semantics --------------------------------------------------------
def test_median_filter_valid_mode_matches_definition() -> None:
    rng = np.random.default_rng(1)
    x = rng.integers(0, 50, size=200)
    for window in (1, 3, 5, 25):
        got = median_filter(x, window)
        assert got.shape == (200 - window + 1,)
        want = [sorted(x[i : i + window].tolist())[window // 2] for i in range(200 - window + 1)]
        assert got.tolist() == want


def test_median_filter_per_column() -> None:
    rng = np.random.default_rng(2)
    x = rng.integers(0, 1000, size=(60, 4)).astype(np.uint32)
    got = median_filter(x, 7)
    assert got.shape == (54, 4)
    for k in range(4):
        assert np.array_equal(got[:, k], median_filter(x[:, k], 7))


@pytest.mark.parametrize("dtype", [np.uint32, np.int64, np.uint16, np.float32, np.float64])
def test_dtype_is_kept_and_outputs_are_input_elements(dtype: type) -> None:
    rng = np.random.default_rng(3)
    x = (rng.random(300) * 1000).astype(dtype)
    out = preprocess(x, 25, 10)
    assert out.dtype == np.dtype(dtype)
    assert np.isin(out, x).all()


def test_uint32_extremes_do_not_overflow() -> None:
    x = np.array([UINT32_MAX, 0, UINT32_MAX, UINT32_MAX - 1, 0], dtype=np.uint32)
    assert median_filter(x, 3).tolist() == [UINT32_MAX, UINT32_MAX - 1, UINT32_MAX - 1]
    assert median_filter(x, 5).tolist() == [UINT32_MAX - 1]


def test_short_input_gives_no_output() -> None:
    assert median_filter(np.arange(24), 25).shape == (0,)
    assert median_filter(np.zeros((24, 3), dtype=np.uint32), 25).shape == (0, 3)
    assert preprocess(np.zeros((24, 3)), 25, 80).shape == (0, 3)
    assert preprocess(np.arange(25), 25, 80).tolist() == [12]


def test_downsample_keeps_index_zero_then_every_step() -> None:
    x = np.arange(10)
    assert downsample(x, 3).tolist() == [0, 3, 6, 9]
    assert downsample(x, 1).tolist() == x.tolist()
    assert downsample(x, 11).tolist() == [0]


def test_preprocess_is_median_then_downsample_with_paper_defaults() -> None:
    rng = np.random.default_rng(4)
    x = rng.integers(0, 2**32, size=(1000, 3), dtype=np.uint32)
    out = preprocess(x)
    assert (DEFAULT_WINDOW, DEFAULT_STEP) == (25, 80)
    assert np.array_equal(out, downsample(median_filter(x, 25), 80))
    assert len(out) == n_outputs(1000) == (1000 - 25) // 80 + 1
    for j in range(len(out)):
        assert np.array_equal(out[j], np.sort(x[j * 80 : j * 80 + 25], axis=0)[12])


def test_spike_is_removed() -> None:
    x = np.full(25, 100, dtype=np.uint32)
    x[12] = UINT32_MAX
    x[3] = 0
    assert preprocess(x, 25, 80).tolist() == [100]


# ---- streaming = batch --------------------------------------------------------
@pytest.mark.parametrize(
    ("window", "step"), [(1, 1), (3, 1), (3, 2), (5, 5), (7, 3), (25, 80), (25, 10), (9, 100)]
)
def test_streaming_equals_batch(window: int, step: int) -> None:
    rng = np.random.default_rng(window * 1000 + step)
    x = rng.integers(0, 2**32, size=(400, 3), dtype=np.uint32)
    sp = StreamingPreprocessor(window, step)
    emitted = [(i, out) for i, v in enumerate(x) if (out := sp.push(v)) is not None]
    batch = preprocess(x, window, step)
    assert len(emitted) == len(batch)
    assert all(np.array_equal(out, b) for (_, out), b in zip(emitted, batch, strict=True))
    # The first output comes with the window-th sample, then one every step.
    assert [i for i, _ in emitted] == [window - 1 + j * step for j in range(len(batch))]
    assert all(out.dtype == np.uint32 for _, out in emitted)


def test_streaming_scalars_and_reset() -> None:
    sp = StreamingPreprocessor(3, 2)
    outs = [sp.push(v) for v in [5, 1, 3, 9, 2, 2, 7]]
    assert outs == [None, None, 3, None, 3, None, 2]
    assert preprocess(np.array([5, 1, 3, 9, 2, 2, 7]), 3, 2).tolist() == [3, 3, 2]
    sp.reset()
    assert [sp.push(v) for v in [4, 4, 4]] == [None, None, 4]


# ---- errors -------------------------------------------------------------------
@pytest.mark.parametrize("window", [0, -1, 2, 24, 257, 3.0, True, "25"])
def test_bad_window_is_refused(window: object) -> None:
    with pytest.raises(PreprocessError, match="median window") as err:
        median_filter(np.arange(30), window)  # type: ignore[arg-type]
    assert "\n" not in str(err.value)
    with pytest.raises(PreprocessError):
        StreamingPreprocessor(window, 80)  # type: ignore[arg-type]


@pytest.mark.parametrize("step", [0, -3, 65536, 1.5, False])
def test_bad_step_is_refused(step: object) -> None:
    with pytest.raises(PreprocessError, match="down-sampling step") as err:
        preprocess(np.arange(30), 25, step)  # type: ignore[arg-type]
    assert "\n" not in str(err.value)
    with pytest.raises(PreprocessError):
        check_parameters(25, step)  # type: ignore[arg-type]


def test_bad_samples_are_refused() -> None:
    assert issubclass(PreprocessError, FloorcalError)
    with pytest.raises(PreprocessError, match="NaN"):
        median_filter(np.array([1.0, np.nan, 2.0]), 3)
    with pytest.raises(PreprocessError, match="shape"):
        median_filter(np.zeros((5, 2, 2)), 3)
    with pytest.raises(PreprocessError, match="dtype"):
        median_filter(np.array(["a", "b", "c"]), 3)
    with pytest.raises(PreprocessError, match="sample"):
        StreamingPreprocessor(3, 1).push(np.zeros((2, 2)))


# ---- shared vectors ---------------------------------------------------------
def _vectors() -> dict:
    return json.loads(VECTORS.read_text(encoding="utf-8"))


def test_vectors_cover_the_required_cases() -> None:
    cases = _vectors()["cases"]
    combos = {(c["window"], c["step"]) for c in cases}
    assert (25, 80) in combos and len(combos) >= 8
    values = [v for c in cases for v in c["input"]]
    assert 0 in values and UINT32_MAX in values
    assert all(0 <= v <= UINT32_MAX for v in values)
    assert any(len(c["input"]) < c["window"] for c in cases)  # no output at all
    assert all(c["window"] <= C_MAX_WINDOW for c in cases)


def test_vectors_match_python_batch_streaming_and_definition() -> None:
    for case in _vectors()["cases"]:
        x = np.array(case["input"], dtype=np.uint32)
        w, s, want = case["window"], case["step"], case["expected"]
        assert preprocess(x, w, s).tolist() == want, case["name"]
        sp = StreamingPreprocessor(w, s)
        assert [int(o) for v in x if (o := sp.push(v)) is not None] == want, case["name"]
        assert naive_preprocess(case["input"], w, s) == want, case["name"]
    for w, s in _vectors()["invalid"]:
        with pytest.raises(PreprocessError):
            check_parameters(w, s)


def _run_c(cases: list[tuple[int, int, list[int]]], tmp_path: Path) -> list[str]:
    if shutil.which("gcc") is None:
        pytest.skip("gcc not installed")
    exe = build_c(
        tmp_path / "pre_driver", [TEST_C / "preprocess_host.c", FIRMWARE / "preprocess.c"]
    )
    lines = [str(len(cases))]
    lines += [" ".join(map(str, (w, s, len(x), *x))) for w, s, x in cases]
    out = subprocess.run(
        [str(exe)], input="\n".join(lines) + "\n", capture_output=True, text=True, check=True
    )
    return out.stdout.splitlines()


def test_vectors_match_c(tmp_path: Path) -> None:
    data = _vectors()
    cases = [(c["window"], c["step"], c["input"]) for c in data["cases"]]
    invalid = [(w, s, [1, 2, 3]) for w, s in data["invalid"]]
    # The default C build holds at most 25 samples: 27 must be refused, not truncated.
    invalid.append((C_MAX_WINDOW + 2, 80, [1, 2, 3]))
    lines = _run_c(cases + invalid, tmp_path)
    assert len(lines) == len(cases) + len(invalid)
    for case, line in zip(data["cases"], lines, strict=False):
        status, *values = line.split()
        assert status == "OK", case["name"]
        assert [int(v) for v in values] == case["expected"], case["name"]
    for line in lines[len(cases) :]:
        assert line == "INVALID"


# ---- generating the vectors -------------------------------------------------
def build_vectors() -> dict:
    """The committed vectors; expected outputs come from the Python implementation."""
    rng = np.random.default_rng(20240601)
    m = UINT32_MAX

    def rand(n: int, hi: int = 2**32) -> list[int]:
        return rng.integers(0, hi, size=n, dtype=np.uint64).astype(int).tolist()

    spikes = [1000] * 200
    for i in range(5, 200, 17):
        spikes[i] = m if i % 2 else 0
    runs: list[int] = []
    for value, length in [(7, 30), (3, 12), (9, 40), (0, 5), (m, 26), (5, 50)]:
        runs += [value] * length
    raw_cases = [
        ("identity w1 s1", 1, 1, rand(20)),
        ("ties w3 s1", 3, 1, [2, 2, 1, 1, 2, 1, 3, 3, 3, 0, 0, 3, 2, 2]),
        ("small w3 s2", 3, 2, [5, 1, 3, 9, 2, 2, 7, 0, m, m, 1]),
        ("spikes w5 s3", 5, 3, spikes[:100]),
        ("spikes w25 s80", 25, 80, spikes),
        ("paper w25 s80 uint32 range", 25, 80, [*rand(600), m, 0, m]),
        ("overlap w25 s10", 25, 10, rand(300, 50)),
        ("every sample w25 s1", 25, 1, rand(120, 5)),
        ("constant runs w7 s7", 7, 7, runs),
        ("constant runs w25 s4", 25, 4, runs),
        ("all equal w25 s80", 25, 80, [123456789] * 200),
        ("alternating extremes w9 s2", 9, 2, [m if i % 2 else 0 for i in range(60)]),
        ("increasing w9 s4", 9, 4, list(range(m - 80, m + 1))),
        ("decreasing w11 s3", 11, 3, list(range(80, 0, -1))),
        ("step beyond input w5 s100", 5, 100, rand(60)),
        ("exactly one window w25 s80", 25, 80, rand(25)),
        ("shorter than window w25 s80", 25, 80, rand(24)),
        ("empty w3 s1", 3, 1, []),
        ("many ties w25 s80", 25, 80, rand(700, 3)),
        ("tcs230-like counts w25 s80", 25, 80, (rng.normal(8000, 300, 900).astype(int)).tolist()),
    ]
    cases = []
    for name, w, s, x in raw_cases:
        expected = preprocess(np.array(x, dtype=np.uint32), w, s).astype(int).tolist()
        cases.append({"name": name, "window": w, "step": s, "input": x, "expected": expected})
    return {
        "description": (
            "Shared pre-processing vectors (docs/classifier_preprocessing.md): output j is "
            "the median of input[j*step : j*step + window]. Checked against "
            "floorcal.classify.preprocess and firmware/lib/floorclass/preprocess.c by "
            "tests/test_preprocess.py, which regenerates this file when run as a script."
        ),
        "invalid": [[0, 80], [2, 80], [24, 80], [25, 0]],
        "cases": cases,
    }


if __name__ == "__main__":
    VECTORS.parent.mkdir(parents=True, exist_ok=True)
    data = build_vectors()
    text = json.dumps(data, indent=None, separators=(",", ":"))
    # One case per line keeps diffs readable.
    body = ",\n".join(json.dumps(c, separators=(",", ":")) for c in data["cases"])
    VECTORS.write_text(
        "{\n"
        f'"description":{json.dumps(data["description"])},\n'
        f'"invalid":{json.dumps(data["invalid"], separators=(",", ":"))},\n'
        f'"cases":[\n{body}\n]\n'
        "}\n",
        encoding="utf-8",
    )
    assert json.loads(VECTORS.read_text(encoding="utf-8")) == json.loads(text)
    print(f"wrote {VECTORS} ({len(data['cases'])} cases)")
