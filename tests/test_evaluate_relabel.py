"""``floorcal evaluate --relabel OLD=NEW``: the floors renamed before the map is built (a swap
is the paper's cross-check of a wrong floor classification), bad values one line."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from floorcal.cli.main import main
from floorcal.log.mcap_io import write_session
from floorcal.sim.simulate import SimConfig, simulate

SWAP = ["--relabel", "carpet1=blue_rubber", "--relabel", "blue_rubber=carpet1"]


@pytest.fixture(scope="module")
def drive(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """A 45 s simulated log on both floors and its true parameters as a params file."""
    config = SimConfig.default()
    config.duration = 45.0
    session = simulate(config, seed=5)
    assert session.floor_class is not None and session.truth is not None
    assert set(session.floor_class.label_names()) == {"carpet1", "blue_rubber"}
    root = tmp_path_factory.mktemp("relabel")
    log, params = root / "drive.mcap", root / "truth.json"
    write_session(log, session)
    params.write_text(json.dumps(session.truth))  # calibration.json's shape
    return log, params


def _evaluate(drive: tuple[Path, Path], out: Path, *extra: str) -> dict:
    log, params = drive
    assert main(["evaluate", str(log), "--params", str(params), "--out", str(out), *extra]) == 0
    return json.loads((out / "evaluation.json").read_text())


def test_swapped_floors_give_a_worse_map(
    drive: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    right = _evaluate(drive, tmp_path / "right")
    swapped = _evaluate(drive, tmp_path / "swapped", *SWAP)
    assert right["relabel"] == {}
    assert swapped["relabel"] == {"carpet1": "blue_rubber", "blue_rubber": "carpet1"}
    assert swapped["scans"] == right["scans"]
    assert swapped["map_information"] < right["map_information"] - 1e-3
    assert "floors relabelled carpet1=blue_rubber, blue_rubber=carpet1" in capsys.readouterr().out
    # Relabelling a floor to itself changes nothing.
    same = _evaluate(drive, tmp_path / "same", "--relabel", "carpet1=carpet1")
    assert same["map_information"] == right["map_information"]


@pytest.mark.parametrize(
    ("relabel", "fragment"),
    [
        (["carpet1"], "expected OLD=NEW (no '=')"),
        (["=carpet1"], "both labels non-empty"),
        (["carpet1= "], "both labels non-empty"),
        (["a=b=c"], "more than one '='"),
        (["carpet1=lino", "carpet1=marble"], "label 'carpet1' given twice"),
    ],
)
def test_bad_values_are_one_line_usage_errors(
    drive: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str],
    relabel: list[str], fragment: str,
) -> None:  # fmt: skip
    log, params = drive
    args = ["evaluate", str(log), "--params", str(params), "--out", str(tmp_path / "o")]
    for value in relabel:
        args += ["--relabel", value]
    with pytest.raises(SystemExit) as stop:
        main(args)
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and fragment in err and "argument --relabel" in err, err
    assert not (tmp_path / "o").exists()


def test_a_label_the_log_lacks_names_the_labels_it_has(
    drive: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    log, params = drive
    out = tmp_path / "o"
    code = main(["evaluate", str(log), "--params", str(params), "--out", str(out),
                 "--relabel", "carpet1=lino", "--relabel", "marble=carpet1"])  # fmt: skip
    assert code == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    assert "no floor 'marble'" in err and "its labels: " in err
    assert "carpet1" in err and "blue_rubber" in err
    assert not (out / "evaluation.json").exists()
