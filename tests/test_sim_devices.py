"""End to end with no hardware: the simulator as live devices on ptys, recorded by floorcal."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from collections import defaultdict
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from floorcal.cli.main import main
from floorcal.log.mcap_io import describe, read_session
from floorcal.log.repair import repair_log
from floorcal.log.session import Session
from floorcal.record.session_file import load_session
from floorcal.record.sim_devices import SimDevices, simulate_for_devices

SIM_S = 150.0


@pytest.fixture(scope="module")
def drive() -> tuple[Session, float]:
    return simulate_for_devices(None, 4, SIM_S)


@pytest.fixture
def devices(drive: tuple[Session, float], tmp_path: Path) -> Iterator[tuple[SimDevices, Path]]:
    session, epoch = drive
    with SimDevices(session, epoch) as sim:
        path = tmp_path / "session.yaml"
        sim.session_file(str(path)).write(path)
        yield sim, path


def _record_cmd(session: Path, out: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "floorcal.cli.main", "record", "--session", str(session),
            "--out", str(out), *extra]  # fmt: skip


def _sim_times(log: Session, start: float) -> dict[str, np.ndarray]:
    """Recorded stamps in simulated session time (s)."""
    off = float(log.info["monotonic_to_unix_s"]) - log.t0  # the stamps count from t0
    out = {name: scans.stamps - off - start for name, scans in log.lasers.items()}
    assert log.wheels is not None and log.colour is not None
    out["wheels"] = log.wheels.stamps - off - start
    out["colour"] = log.colour.stamps - off - start
    return out


def _colour_errors(log: Session, sim: Session, epoch: float, t: np.ndarray) -> np.ndarray:
    """Stamp error of each recorded colour sample against the simulated set it carries."""
    assert sim.colour is not None and log.colour is not None
    by_value: dict[tuple[float, ...], list[float]] = defaultdict(list)
    for rgbc, stamp in zip(sim.colour.rgbc.tolist(), sim.colour.stamps - epoch, strict=True):
        by_value[tuple(rgbc)].append(stamp)
    errors = []
    for k, rgbc in enumerate(log.colour.rgbc.tolist()):
        candidates = np.asarray(by_value[tuple(rgbc)])
        errors.append(t[k] - candidates[np.argmin(np.abs(candidates - t[k]))])
    return np.asarray(errors)


def _wheel_lag(log: Session, sim: Session, epoch: float, t: np.ndarray) -> float:
    """The time shift that best lays the recorded wheel angles on the simulated ones, s."""
    assert log.wheels is not None and sim.wheels is not None
    st = sim.wheels.stamps - epoch
    best = (np.inf, 0.0)
    for lag in np.arange(-0.05, 0.05, 0.001):
        spread = 0.0
        for col in (0, 1):
            truth = np.interp(t - lag, st, sim.wheels.position[:, col])
            spread += float(np.std(log.wheels.position[:, col] - truth))
        best = min(best, (spread, float(lag)))
    return best[1]


def test_record_simulated_drive_end_to_end(
    devices: tuple[SimDevices, Path], drive: tuple[Session, float], tmp_path: Path
) -> None:
    sim_devices, session_path = devices
    sim, epoch = drive
    out = tmp_path / "rec.mcap"
    assert main(["record", "--session", str(session_path), "--out", str(out),
                 "--duration", "6", "--label", "carpet1"]) == 0  # fmt: skip
    assert sim_devices.errors() == []
    topics, _ = describe(out)
    counts = {t.topic: t.count for t in topics}
    assert set(counts) == {
        "/laser1/scan",
        "/laser2/scan",
        "/wheels",
        "/floor/colour",
        "/floor/class",
    }
    # rates over the 6 s (plus what arrived while the colour board hand-shook)
    assert 55 <= counts["/laser1/scan"] <= 85 and 55 <= counts["/laser2/scan"] <= 85
    assert 290 <= counts["/wheels"] <= 420
    assert 560 <= counts["/floor/colour"] <= 700
    assert 55 <= counts["/floor/class"] <= 85
    log = read_session(out)
    assert log.info["label"] == "carpet1" and log.info["simulation"]["seed"] == 4
    assert log.truth == sim.truth and "truth" not in log.info["simulation"]  # scored as simulated
    start = float(load_session(session_path).simulation["start_monotonic_s"])
    t = _sim_times(log, start)
    # scans: each recorded scan is a simulated one (same ranges), stamped within a few ms
    for name, scans in log.lasers.items():
        truth = sim.lasers[name]
        tt = truth.stamps - epoch
        k = np.abs(t[name][:, None] - tt[None, :]).argmin(axis=1)
        err = t[name] - tt[k]
        # The laser's clock is mapped by the lower envelope of its arrivals, which needs an
        # arrival with little delay to settle: on a host that takes CPU from this machine
        # the first two seconds still held 7-10 ms (two full-suite runs), 4.5-5.5 ms after.
        settled = t[name] > t[name][0] + 2.0
        assert np.percentile(np.abs(err[settled]), 95) < 0.008, name
        rec = np.nan_to_num(scans.ranges[:, :681], nan=-1, posinf=-1)
        ref = np.nan_to_num(np.round(truth.ranges[k] * 1000) / 1000, nan=-1, posinf=-1)
        assert np.allclose(rec, ref, atol=1.5e-3), name
    colour_err = _colour_errors(log, sim, epoch, t["colour"])
    settled = t["colour"] > t["colour"][0] + 1.0
    assert np.percentile(np.abs(colour_err[settled]), 95) < 0.003
    # The Pioneer has no clock: its stamps are its SIP cycles mapped to the host's clock,
    # so the host's scheduling does not show in them.
    assert abs(_wheel_lag(log, sim, epoch, t["wheels"])) < 0.008
    # every stream's header stamps go forward (bench_record_load.py: also under load)
    for topic, data in [("/wheels", log.wheels), ("/floor/colour", log.colour),
                        ("/floor/class", log.floor_class), *log.lasers.items()]:  # fmt: skip
        assert data is not None and np.all(np.diff(data.stamps) > 0), topic
    wheel_steps = np.diff(log.wheels.stamps)[100:]  # the mapping settled (2 s at 50 Hz)
    assert np.abs(wheel_steps - 0.02).max() < 1e-3  # the 20 ms SIP cycle


def test_unplugged_device_is_reported_and_reconnected(
    devices: tuple[SimDevices, Path], tmp_path: Path
) -> None:
    sim_devices, session_path = devices
    out = tmp_path / "rec.mcap"
    proc = subprocess.Popen(
        _record_cmd(session_path, out, "--duration", "9"), stderr=subprocess.PIPE, text=True
    )
    time.sleep(4.0)
    unplugged_at = time.monotonic()
    sim_devices.unplug("laser1", absent_s=1.0)
    sim_devices.unplug("colour", absent_s=1.0)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    assert "laser1:" in err and "reconnecting" in err
    assert "laser1: reconnected after" in err and "colour: reconnected after" in err
    log = read_session(out)
    start = float(load_session(session_path).simulation["start_monotonic_s"])
    t = _sim_times(log, start)
    cut = unplugged_at - start
    # the others kept recording; the unplugged ones came back
    assert np.diff(t["laser2"]).max() < 0.25 and np.diff(t["wheels"]).max() < 0.1
    assert np.diff(t["laser1"]).max() > 0.9 and (t["laser1"] > cut + 2.0).sum() > 10
    assert (t["colour"] > cut + 2.5).sum() > 100


def test_kill_9_then_repair_recovers_up_to_the_last_second(
    devices: tuple[SimDevices, Path], tmp_path: Path
) -> None:
    _, session_path = devices
    out = tmp_path / "rec.mcap"
    proc = subprocess.Popen(_record_cmd(session_path, out), stderr=subprocess.DEVNULL)
    time.sleep(6.0)
    killed_at = time.monotonic()
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=10)
    fixed = tmp_path / "fixed.mcap"
    assert main(["repair", str(out), "--out", str(fixed)]) == 0
    log = read_session(fixed)
    assert log.info["source"] == "floorcal record"
    off = float(log.info["monotonic_to_unix_s"]) - log.t0  # the stamps count from t0
    # every topic is there up to the last second before the kill
    assert log.wheels is not None and log.colour is not None and log.floor_class is not None
    for name, stamps in [("wheels", log.wheels.stamps), ("colour", log.colour.stamps),
                         ("class", log.floor_class.stamps),
                         *((n, s.stamps) for n, s in log.lasers.items())]:  # fmt: skip
        assert killed_at - (stamps[-1] - off) < 1.3, name
    assert len(log.lasers) == 2
    report = repair_log(out, tmp_path / "again.mcap")
    assert report.messages == len(log.colour) + len(log.wheels) + len(log.floor_class) + sum(
        len(s) for s in log.lasers.values()
    )


def test_sigterm_closes_the_log_properly(devices: tuple[SimDevices, Path], tmp_path: Path) -> None:
    _, session_path = devices
    out = tmp_path / "rec.mcap"
    proc = subprocess.Popen(_record_cmd(session_path, out), stderr=subprocess.PIPE, text=True)
    time.sleep(4.0)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    assert f"wrote {out}" in err
    log = read_session(out)  # a complete file: footer, summary
    assert log.wheels is not None and len(log.wheels) > 100 and len(log.lasers) == 2


def test_sim_devices_command_writes_the_session_file_and_ends_on_sigterm(tmp_path: Path) -> None:
    path = tmp_path / "session.yaml"
    proc = subprocess.Popen(
        [sys.executable, "-m", "floorcal.cli.main", "sim-devices", "--session-file", str(path),
         "--seed", "1", "--duration", "30"],
        stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 60
        while not path.exists() and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.2)
        session = load_session(path)
        assert {d.kind for d in session.devices.values()} == {"urg04lx", "pioneer", "colour_board"}
        assert all(Path(d.port).exists() for d in session.devices.values())
    finally:
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    assert all(not Path(d.port).exists() for d in session.devices.values())


def _calibration_errors(result_dir: Path, truth: dict) -> dict[str, float]:
    import json

    cal = json.loads((result_dir / "calibration.json").read_text())
    floors = cal["floors"].get("default")
    errors: dict[str, float] = {}
    for name, pose in truth["lasers"].items():
        got = cal["lasers"][name]
        errors[f"{name}.xy"] = float(np.hypot(got["x"] - pose["x"], got["y"] - pose["y"]))
        errors[f"{name}.yaw"] = abs(got["yaw"] - pose["yaw"])
    if floors is None:
        for label, values in truth["floors"].items():
            got = cal["floors"][label]
            errors[f"{label}.left"] = abs(got["left_radius"] - values["left_radius"])
            errors[f"{label}.right"] = abs(got["right_radius"] - values["right_radius"])
    return errors


def test_recorded_drive_calibrates_as_well_as_a_simulated_log(
    devices: tuple[SimDevices, Path], drive: tuple[Session, float], tmp_path: Path
) -> None:
    _, session_path = devices
    out = tmp_path / "rec.mcap"
    record_s = 40.0
    assert main(["record", "--session", str(session_path), "--out", str(out),
                 "--duration", str(record_s)]) == 0  # fmt: skip
    # the same drive, as `floorcal simulate` writes it
    simulated = tmp_path / "sim.mcap"
    assert main(["simulate", "--out", str(simulated), "--seed", "4",
                 "--duration", str(record_s + 3)]) == 0  # fmt: skip
    quick = ["--preset", "paper", "--set", "generations=30", "--set", "swarm_size=16", "--quiet",
             "--seed", "1"]  # fmt: skip
    assert main(["calibrate", str(out), "--out", str(tmp_path / "c_rec"), *quick]) == 0
    assert main(["calibrate", str(simulated), "--out", str(tmp_path / "c_sim"), *quick]) == 0
    truth = read_session(simulated).truth
    assert truth is not None
    import json

    mi = {
        name: json.loads((tmp_path / name / "calibration.json").read_text())["map_information"]
        for name in ("c_rec", "c_sim")
    }
    assert abs(mi["c_rec"] - mi["c_sim"]) < 0.005, mi  # as crisp a map from the recording
    rec_err = _calibration_errors(tmp_path / "c_rec", truth)
    sim_err = _calibration_errors(tmp_path / "c_sim", truth)
    for key, value in sim_err.items():
        limit = 0.01 if key.endswith(".xy") else 0.02 if key.endswith(".yaw") else 0.001
        print(f"{key}: recorded {rec_err[key]:.5f}, simulated {value:.5f}")
        assert rec_err[key] <= 2 * value + limit, (key, rec_err[key], value)


def test_record_with_params_writes_live_odometry(
    devices: tuple[SimDevices, Path], drive: tuple[Session, float], tmp_path: Path
) -> None:
    """The board's floor decisions and the Pioneer's wheels, through the ptys, into /odom."""
    import json

    from floorcal.log.odom_io import read_odometry
    from floorcal.odometry import FloorAwareOdometry, session_odometry

    _, session_path = devices
    sim, _ = drive
    assert sim.truth is not None
    params = tmp_path / "calibration.json"
    params.write_text(json.dumps({"floors": sim.truth["floors"], "lasers": sim.truth["lasers"]}))
    out = tmp_path / "rec.mcap"
    assert main(["record", "--session", str(session_path), "--out", str(out),
                 "--duration", "5", "--params", str(params)]) == 0  # fmt: skip
    counts = {t.topic: t.count for t in describe(out)[0]}
    log = read_session(out)
    live = read_odometry(out)
    offline = session_odometry(log, FloorAwareOdometry.from_file(params), 0.0).track
    # One /odom per wheel reading, less any whose stamp repeats the one before (a loaded
    # machine can stamp two readings alike): as many as the offline odometry has rows.
    assert counts["/odom"] == counts["/tf"] == len(offline.stamps) and counts["/tf_static"] == 1
    assert counts["/wheels"] - counts["/odom"] == int(np.sum(np.diff(log.wheels.stamps) <= 0))
    np.testing.assert_allclose(live.pose, offline.pose, atol=2e-3)
    assert np.hypot(*np.diff(live.pose[:, :2], axis=0).T).sum() > 0.1  # it moved


def test_a_failed_device_is_restarted_on_its_port(devices: tuple[SimDevices, Path]) -> None:
    sim_devices, _ = devices
    name, plugged = next(iter(sim_devices.devices.items()))
    first, plugs = plugged.server, plugged.plugs
    first.errors.append(RuntimeError("a bug in the simulated device"))
    failed = sim_devices.restart_failed()
    assert [(n, str(e)) for n, e in failed] == [(name, "a bug in the simulated device")]
    assert plugged.server is not first and plugged.plugs == plugs + 1
    assert sim_devices.restart_failed() == []  # the new one is well
    assert Path(plugged.spec.port).exists()  # the same port, pointing at the new device
