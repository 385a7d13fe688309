"""calibration.json's keys of the calibration run, and the table of its parameters.

:func:`calibration_json` is calibration.json as a JSON-ready dict: the parameters and
the nominal ones in the robot's shape (:mod:`floorcal.robot.calibration`), and around
them the run's figures: map_information (of one defined map, whatever the preset,
:func:`report_map_description`), the optimised objective's name and value,
evaluations (every stage), elapsed_s (and stage_seconds, the wall time of every
stage) and history, plus spread, settings, warnings, at_bound, undetermined and the
numbers behind it (determination), the parameters the config fixes (fixed: min = max,
not searched, neither determined nor undetermined, spread 0), whether Ctrl-C stopped the
run (interrupted, interrupted_stage: then the best parameters evaluated so far, spread
null, no determination), grid, restarts and (with a truth) the error against it
(:func:`parameter_errors`). :func:`json_text` is its text.

:func:`parameter_table` is what ``floorcal calibrate`` prints of the same numbers:
every parameter with its spread and, with a truth, its error, by the same rules.
"""

from __future__ import annotations

import dataclasses
import json
import math
from typing import TYPE_CHECKING, Any

import numpy as np
from rich.table import Table

from floorcal.calib.engine import FLAT_DROP, MIN_BLOCKS
from floorcal.robot.calibration import (
    FLOOR_KEYS,
    LASER_KEYS,
    NOMINAL,
    TIME_OFFSET,
    Calibration,
    nominal_section,
)

if TYPE_CHECKING:
    from floorcal.calib.engine import CalibrationResult

RELATIVE_KEYS = ("left_radius", "right_radius", "inv_separation", "separation")
UNITS = {
    "left_radius": "m",
    "right_radius": "m",
    "inv_separation": "1/m",
    "separation": "m",
    "x": "m",
    "y": "m",
    "yaw": "rad",
    TIME_OFFSET: "s",
}


# --- calibration.json ---------------------------------------------------------------------------


def _plain(value: Any) -> Any:
    """``value`` with numpy types made plain and non-finite floats made None (JSON null)."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple | np.ndarray):
        return [_plain(v) for v in value]
    if isinstance(value, bool | np.bool_):
        return bool(value)
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        return float(value) if math.isfinite(value) else None
    return value


def _wrap(angle: float) -> float:
    """``angle`` in [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def _truth_values(truth: Calibration | None) -> dict[str, dict[str, dict[str, float]]]:
    """The true value of every parameter the truth gives, by group, name and key."""
    return truth.to_dict() if truth is not None else {"floors": {}, "lasers": {}}


def _keys_of(entry: dict[str, float], keys: tuple[str, ...]) -> tuple[str, ...]:
    """``keys``, and a laser's time offset when its entry has one."""
    return (*keys, TIME_OFFSET) if TIME_OFFSET in entry else keys


def _error(value: float, true: float, key: str) -> float:
    return _wrap(value - true) if key == "yaw" else value - true


def parameter_errors(result: CalibrationResult, truth: Calibration) -> dict[str, Any]:
    """``value - truth`` per parameter (yaw wrapped), plus ``<key>_percent`` for the radii,
    ``inv_separation`` and ``separation``; parameters the truth lacks are left out."""
    params = result.params
    true_values = _truth_values(truth)
    out: dict[str, Any] = {"floors": {}, "lasers": {}}
    for group, keys in (("floors", FLOOR_KEYS), ("lasers", LASER_KEYS)):
        for name, entry in params[group].items():
            errs: dict[str, float] = {}
            for key in _keys_of(entry, keys):
                true = true_values[group].get(name, {}).get(key)
                if true is None:
                    continue
                errs[key] = _error(entry[key], true, key)
                if key in RELATIVE_KEYS:
                    errs[f"{key}_percent"] = 100.0 * errs[key] / true if true else math.nan
            if errs:
                out[group][name] = errs
    return out


def report_map_description(result: CalibrationResult) -> dict[str, Any]:
    """What the map of ``map_information`` (and of the pictures) is built from."""
    settings = result.problem.settings
    return {
        "projection": settings.projection,
        "scan_step": settings.scan_step,
        "beam_step": settings.beam_step,
        "scans": len(result.problem.scans),
        "resolution": result.problem.grid.resolution,
    }


def calibration_json(
    result: CalibrationResult, truth: Calibration | None = None
) -> dict[str, Any]:
    """calibration.json as a JSON-ready dict (docs/method.md, "What is reported")."""
    space = result.problem.space
    grid = result.problem.grid
    params = result.params
    data: dict[str, Any] = {
        "floors": params["floors"],
        "lasers": params["lasers"],
        "map_information": result.map_information,
        "evaluations": result.evaluations,
        "elapsed_s": result.elapsed_s,
        "stage_seconds": dict(result.seconds),
        "history": [dict(h) for h in result.history],
        "objective": result.settings.objective,
        # An interrupted calibration's spread is unknown (null), not zero; a fixed
        # parameter's is 0 (and the parameter is in ``fixed``).
        "spread": None if result.interrupted else result.spread_dict(),
        "settings": dataclasses.asdict(result.settings),
        "warnings": list(result.warnings),
        "at_bound": list(result.at_bound),
        "undetermined": result.undetermined,
        "fixed": result.fixed,
        "interrupted": result.interrupted,
        "interrupted_stage": result.interrupted_stage or None,
        "determination": {name: dataclasses.asdict(d) for name, d in result.determination.items()},
        "objective_value": result.objective_value,
        "time_offset_scan": {o.laser: o.as_dict() for o in result.time_offset_scans},
        "checks": dict(result.checks),
        "map": report_map_description(result),
        NOMINAL: nominal_section(
            result.nominal,
            map_information=result.nominal_map_information,
            objective_value=result.nominal_objective_value,
        ),
        "grid": {
            "resolution": grid.resolution,
            "origin": [grid.x0, grid.y0],
            "width": grid.width,
            "height": grid.height,
        },
        "restarts": [
            {"objective_value": f, **space.calibration(x).to_dict()}
            for x, f in zip(result.restarts_x, result.restarts_f, strict=True)
        ],
    }
    if truth is not None:
        data["error"] = parameter_errors(result, truth)
    return _plain(data)


def json_text(data: dict[str, Any]) -> str:
    return json.dumps(data, indent=2, allow_nan=False) + "\n"


# --- the table ----------------------------------------------------------------------------------


def _error_text(value: float, true: float, key: str) -> str:
    err = _error(value, true, key)
    if key in ("x", "y"):
        return f"{err * 1000:+.2f} mm"
    if key == "yaw":
        return f"{math.degrees(err):+.3f} deg"
    if key == TIME_OFFSET:
        return f"{err * 1000:+.1f} ms"
    return f"{100.0 * err / true:+.3f} %" if true else "-"


def _number(value: float | None) -> str:
    return "-" if value is None or not math.isfinite(value) else f"{value:.6g}"


SYMBOLS = {"left_radius": "Rl", "right_radius": "Rr", "inv_separation": "l", "separation": "B",
           "x": "x", "y": "y", "yaw": "yaw", TIME_OFFSET: "dt"}  # fmt: skip


def _spread_text(spread: float, value: float, key: str) -> str:
    if not math.isfinite(spread):
        return "-"
    if key in ("x", "y"):
        return f"{spread * 1000:.2f} mm"
    if key == "yaw":
        return f"{math.degrees(spread):.3f} deg"
    if key == TIME_OFFSET:
        return f"{spread * 1000:.1f} ms"
    return f"{100.0 * spread / abs(value):.3f} %" if value else "-"


def _determined_text(result: CalibrationResult, name: str) -> str:
    """'fixed' for a parameter the config fixes, 'not determined (...)' for one the log does
    not determine, else ''."""
    if name in result.fixed:
        return "fixed"
    d = result.determination.get(name)
    if d is None or d.determined:
        return ""
    why = ("at a bound" if d.at_bound else "flat" if d.objective_drop < FLAT_DROP
           else "few stretches" if d.blocks < MIN_BLOCKS else "spread")  # fmt: skip
    return f"not determined ({why})"


def parameter_table(result: CalibrationResult, truth: Calibration | None = None) -> Table:
    """Every parameter (the paper's symbols) with its value and unit, spread (±; "fixed"
    for one the config fixes, "-" when unknown: an interrupted run), and with ``truth`` the
    true value and the error (mm for x/y, deg for yaw, % for Rl, Rr, l and B). One extra
    row per floor for the separation B = 1/l."""
    params = result.params
    spread = result.spread_dict()
    true_values = _truth_values(truth)
    stopped = " (interrupted: best so far, no spread)" if result.interrupted else ""
    title = f"Calibration{stopped}: I(m) = {result.map_information:.4f} bits/cell"
    table = Table(title=title, min_width=len(title) + 4)  # the title on one line
    table.add_column("parameter")
    table.add_column("value", justify="right")
    table.add_column("±", justify="right")
    if truth is not None:
        table.add_column("true", justify="right")
        table.add_column("error", justify="right")
    for group, group_keys in (("floors", FLOOR_KEYS), ("lasers", LASER_KEYS)):
        for name, entry in params[group].items():
            keys = _keys_of(entry, group_keys)
            for key in keys:
                optimised = f"{name}.{'inv_separation' if key == 'separation' else key}"
                row = [
                    f"{name}.{SYMBOLS[key]}",
                    f"{_number(entry[key])} {UNITS[key]}",
                    _determined_text(result, optimised)
                    or _spread_text(spread[group][name][key], entry[key], key),
                ]
                if truth is not None:
                    true = true_values[group].get(name, {}).get(key)
                    row += (
                        ["-", "-"]
                        if true is None
                        else [_number(true), _error_text(entry[key], true, key)]
                    )
                table.add_row(*row, end_section=group == "floors" and key == keys[-1])
    return table
