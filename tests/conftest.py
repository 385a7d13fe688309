"""Shared fixtures: small synthetic sessions built directly from the containers."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from floorcal.log.session import ColourSamples, FloorClasses, LaserScans, Session, WheelData

T0 = 1_700_000_000.0
URG_STEP = 2 * np.pi / 1024


def make_session(seconds: float = 5.0, lasers: int = 2, seed: int = 0) -> Session:
    """A small session with every contract topic, random but plausible values."""
    rng = np.random.default_rng(seed)
    n_wheel = int(seconds * 50)
    n_scan = int(seconds * 10)
    n_colour = int(seconds * 100)
    wheels = WheelData(
        stamps=T0 + np.arange(n_wheel) * 0.02,
        position=np.cumsum(rng.normal(0.02, 0.005, (n_wheel, 2)), axis=0),
        velocity=rng.normal(1.0, 0.1, (n_wheel, 2)),
    )
    scans = {}
    for j in range(lasers):
        ranges = np.round(rng.uniform(0.02, 4.0, (n_scan, 681)), 3).astype(np.float32)
        ranges[rng.random(ranges.shape) < 0.01] = np.nan
        ranges[rng.random(ranges.shape) < 0.01] = np.inf
        name = f"laser{j + 1}"
        scans[name] = LaserScans(
            frame_id=name,
            stamps=T0 + 0.013 * j + np.arange(n_scan) * 0.1,
            ranges=ranges,
            angle_min=-340 * URG_STEP,
            angle_increment=URG_STEP,
            range_min=0.02,
            range_max=4.0,
        )
    colour = ColourSamples(
        stamps=T0 + np.arange(n_colour) * 0.01,
        rgbc=rng.uniform(2000, 20000, (n_colour, 4)).astype(np.float32),
        leds_on=rng.random(n_colour) > 0.1,
    )
    labels = np.where(np.arange(n_scan) < n_scan // 2, "carpet1", "blue_rubber")
    floor = FloorClasses(
        stamps=T0 + np.arange(n_scan) * 0.1,
        class_id=(labels == "blue_rubber").astype(np.uint8),
        labels=labels,
    )
    truth = {
        "floors": {
            "carpet1": {"left_radius": 0.0945, "right_radius": 0.096, "inv_separation": 2.79},
        },
        "lasers": {"laser1": {"x": 0.07, "y": -0.139, "yaw": -0.8}},
    }
    info = {"robot": "synthetic", "seed": seed, "note": "test fixture"}
    return Session(wheels, scans, colour, floor, info, truth)


@pytest.fixture
def session() -> Session:
    return make_session()


# What a fresh interpreter loads for a command (start-up tests).
HEAVY = ("sklearn", "skl2onnx", "onnx", "onnxruntime", "matplotlib", "numba", "scipy", "cma")
CLASSIFIER = ("sklearn", "skl2onnx", "onnx", "onnxruntime")

# Runs the command in a fresh interpreter, then prints the top-level packages it loaded.
PROBE = """
import json, sys
from floorcal.cli.main import main
try:
    status = main(sys.argv[1:])
except SystemExit as exit:
    status = exit.code
print(json.dumps({"status": status, "loaded": sorted({m.split(".")[0] for m in sys.modules})}))
"""


def loaded_by(*args: str) -> tuple[int, set[str]]:
    done = subprocess.run(
        [sys.executable, "-c", PROBE, *args], capture_output=True, text=True, check=True
    )
    report = json.loads(done.stdout.strip().splitlines()[-1])
    return report["status"], set(report["loaded"])
