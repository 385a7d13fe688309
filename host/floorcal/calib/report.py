"""The calibration's output files and figures.

:func:`write_calibration` writes, into one directory:

- ``calibration.json``: the parameters (:mod:`floorcal.robot.calibration`), map_information
  (of one defined map, whatever the preset), the optimised objective's name and value,
  the nominal parameters with both figures, evaluations (every stage), elapsed_s (and
  stage_seconds, the wall time of every stage) and history, plus spread, settings,
  warnings, at_bound, undetermined and the numbers behind it (determination), grid,
  restarts and (with a truth) the error against it;
- ``calibration.yaml``: ROS-friendly static transforms base_link -> laser and
  the wheel parameters per floor;
- ``map.pgm`` + ``map.yaml``: the map in ROS map_server format;
- ``map.png``: the map with the trajectory coloured by floor (the paper's Fig. 10);
- ``mi.png``: the optimised objective per stage, and I(m) of the best so far (the
  paper's Figs. 8-9);
- ``lasers.launch.py``, ``lasers.urdf.xacro`` and ``diff_drive_<floor>.yaml``: the
  same parameters for ROS 2 (:mod:`floorcal.calib.ros_files`).

Every file is rendered in memory first, then written to a temporary file in
the same directory and moved into place with ``os.replace``: a failure never
leaves a half-written file. Figures are drawn on :class:`matplotlib.figure.Figure`
directly (no pyplot, so no global state or GUI backend; PNGs render with Agg).
"""

from __future__ import annotations

import dataclasses
import io
import json
import math
import textwrap
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import yaml
from rich.table import Table

from floorcal.atomic import write_bytes

if TYPE_CHECKING:  # matplotlib loads only when a figure is drawn (0.25 s at start-up)
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure, SubFigure
from floorcal.calib.engine import FLAT_DROP, MIN_BLOCKS, CalibrationResult
from floorcal.calib.grid import GridSpec, probability, unpack
from floorcal.calib.objectives import OBJECTIVES
from floorcal.calib.ros_files import number_text, ros2_files, ros_yaml_text
from floorcal.errors import FloorcalError, os_reason
from floorcal.robot.calibration import FLOOR_KEYS, LASER_KEYS, TIME_OFFSET, Calibration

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

# ROS map_server (negate 0): occupancy = (255 - pixel) / 255.
PGM_UNKNOWN = 205
OCCUPIED_THRESH = 0.65
FREE_THRESH = 0.196

FIGSIZE = (8.0, 6.0)  # in
DPI = 120


class ReportError(FloorcalError):
    """The output files cannot be written; the message names the path."""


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
        "spread": result.spread_dict(),
        "settings": dataclasses.asdict(result.settings),
        "warnings": list(result.warnings),
        "at_bound": list(result.at_bound),
        "undetermined": result.undetermined,
        "determination": {name: dataclasses.asdict(d) for name, d in result.determination.items()},
        "objective_value": result.objective_value,
        "map": report_map_description(result),
        "nominal": {
            "map_information": result.nominal_map_information,
            "objective_value": result.nominal_objective_value,
            **result.nominal.to_dict(),
        },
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


# --- map.pgm / map.yaml -------------------------------------------------------------------------


def map_image(counts: np.ndarray, spec: GridSpec) -> np.ndarray:
    """The map as map_server pixels (negate 0), uint8 (height, width), top row = highest y.

    pixel = round((1 - p) * 255) for observed cells, 205 for cells never observed.
    """
    n_free, n_occ = unpack(np.asarray(counts), spec)
    with np.errstate(over="ignore"):
        p = probability(n_free, n_occ)
    pixels = np.rint((1.0 - p) * 255.0).clip(0, 255).astype(np.uint8)
    pixels[(n_free + n_occ) == 0] = PGM_UNKNOWN
    return np.ascontiguousarray(pixels[::-1])


def pgm_bytes(image: np.ndarray) -> bytes:
    """A binary (P5) 8-bit PGM of ``image`` (rows top to bottom)."""
    image = np.asarray(image, dtype=np.uint8)
    height, width = image.shape
    return f"P5\n{width} {height}\n255\n".encode("ascii") + image.tobytes()


def read_pgm(path: str | Path) -> np.ndarray:
    """A binary 8-bit PGM (P5) as a uint8 (height, width) array; comments are skipped."""
    data = Path(path).read_bytes()
    fields: list[bytes] = []
    pos = 0
    while len(fields) < 4:
        while pos < len(data) and data[pos : pos + 1].isspace():
            pos += 1
        if data[pos : pos + 1] == b"#":
            pos = data.index(b"\n", pos) + 1
            continue
        start = pos
        while pos < len(data) and not data[pos : pos + 1].isspace():
            pos += 1
        fields.append(data[start:pos])
    magic, width, height, maxval = fields[0], int(fields[1]), int(fields[2]), int(fields[3])
    if magic != b"P5" or maxval != 255:
        raise ValueError(f"{path}: not an 8-bit binary PGM (magic {magic!r}, maxval {maxval})")
    pixels = np.frombuffer(data, dtype=np.uint8, count=width * height, offset=pos + 1)
    return pixels.reshape(height, width)


def map_yaml_text(spec: GridSpec, image: str = "map.pgm") -> str:
    """map.yaml for ROS map_server; the origin is the pose of the lower-left pixel.

    Numbers are rounded (:func:`~floorcal.calib.ros_files.number_text`): the grid's
    edges are multiples of the resolution, whose float noise (-6.1000000000000005) means nothing.
    """
    return (
        f"image: {image}\n"
        f"resolution: {number_text(spec.resolution)}\n"
        f"origin: [{number_text(spec.x0)}, {number_text(spec.y0)}, 0.0]\n"
        "negate: 0\n"
        f"occupied_thresh: {OCCUPIED_THRESH}\n"
        f"free_thresh: {FREE_THRESH}\n"
        "mode: trinary\n"
    )


def read_map_yaml(path: str | Path) -> dict[str, Any]:
    """map.yaml as a dict."""
    return yaml.safe_load(Path(path).read_text(encoding="utf-8"))


# --- figures ------------------------------------------------------------------------------------


def png_bytes(fig: Figure) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI)
    return buf.getvalue()


POSES_ACROSS = 40
"""map.png marks one scan pose per 1/40 of its view's longer side of path at most: more
would merge into a band that hides the floor colour of the trajectory under them."""


def floor_colours(n: int) -> list[Any]:
    # Saturated colours that stand out on a grey map.
    base = ["tab:blue", "tab:orange", "tab:green", "tab:purple", "tab:cyan", "tab:olive"]
    return [base[i % len(base)] for i in range(n)]


def floor_paths(
    traj: np.ndarray, floor_of_interval: np.ndarray, n_floors: int
) -> list[np.ndarray]:
    """Per floor, its runs of the trajectory as one (K, 2) polyline with NaN rows between runs.

    Interval k joins samples k and k + 1, so a run of intervals [a, b) is samples a..b.
    """
    floor_of = np.asarray(floor_of_interval)
    starts = np.concatenate([[0], np.flatnonzero(np.diff(floor_of)) + 1])
    ends = np.concatenate([starts[1:], [len(floor_of)]])
    parts: list[list[np.ndarray]] = [[] for _ in range(n_floors)]
    gap = np.full((1, 2), np.nan)
    for a, b in zip(starts, ends, strict=True):
        if b > a:
            parts[floor_of[a]] += [traj[a : b + 1], gap]
    return [np.concatenate(p) if p else np.zeros((0, 2)) for p in parts]


def _spaced_poses(poses: np.ndarray, spacing: float) -> np.ndarray:
    """The first of ``poses`` (in time order) in every ``spacing`` metres of path travelled
    through them: evenly spaced marks, and one for a stop or a spin on the spot."""
    steps = np.hypot(*np.diff(poses[:, :2], axis=0).T)
    travelled = np.concatenate([[0.0], np.cumsum(steps)])
    _, first = np.unique(np.floor(travelled / spacing), return_index=True)
    return poses[first]


def map_view(ax: Axes, image: np.ndarray, spec: GridSpec, traj: np.ndarray) -> None:
    """Limit ``ax`` to the observed cells and the trajectory: the grid has a margin for
    other parameters' maps, which would shrink the map to a corner of the figure."""
    x1 = spec.x0 + spec.width * spec.resolution
    y1 = spec.y0 + spec.height * spec.resolution
    rows, cols = np.nonzero(image != PGM_UNKNOWN)
    if not len(rows):
        return
    margin = 0.3  # m
    xs = np.concatenate([spec.x0 + np.array([cols.min(), cols.max() + 1]) * spec.resolution,
                         traj[:, 0]])  # fmt: skip
    ys = np.concatenate([y1 - np.array([rows.max() + 1, rows.min()]) * spec.resolution,
                         traj[:, 1]])  # fmt: skip
    ax.set_xlim(max(xs.min() - margin, spec.x0), min(xs.max() + margin, x1))
    ax.set_ylim(max(ys.min() - margin, spec.y0), min(ys.max() + margin, y1))


def map_figure(result: CalibrationResult) -> Figure:
    """The map in grey with the trajectory coloured by floor, the scan poses, start and end
    (the paper's Fig. 10); axes in metres."""
    spec = result.problem.grid
    image = map_image(result.grid_counts, spec)
    x1 = spec.x0 + spec.width * spec.resolution
    y1 = spec.y0 + spec.height * spec.resolution
    from matplotlib import patheffects
    from matplotlib.figure import Figure

    fig = Figure(figsize=FIGSIZE, layout="constrained")
    ax = fig.add_subplot()
    ax.imshow(image, cmap="gray", vmin=0, vmax=255, origin="upper", interpolation="nearest",
              extent=(spec.x0, x1, spec.y0, y1))  # fmt: skip

    traj = np.asarray(result.trajectory)[:, :2]
    floors = result.problem.space.floors
    paths = floor_paths(traj, result.problem.floor_of_interval, len(floors))
    # A white casing keeps the floor colour legible where the path crosses dark walls.
    casing = [patheffects.withStroke(linewidth=3.2, foreground="white")]
    handles = []
    for label, colour, path in zip(floors, floor_colours(len(floors)), paths, strict=True):
        if len(path):
            handles += ax.plot(path[:, 0], path[:, 1], "-", color=colour, lw=1.6,
                               path_effects=casing, label=f"floor {label}", zorder=3)  # fmt: skip

    map_view(ax, image, spec, traj)
    # Above the trajectory but small and spaced out, so its colour shows between them.
    poses = np.asarray(result.scan_poses)
    if len(poses):
        spacing = max(np.ptp(ax.get_xlim()), np.ptp(ax.get_ylim())) / POSES_ACROSS
        shown = _spaced_poses(poses, spacing)
        which = f"; a mark per {spacing:.2g} m" if len(shown) < len(poses) else ""
        handles += ax.plot(shown[:, 0], shown[:, 1], "o", ms=2.5, mfc="black", mec="white",
                           mew=0.4, label=f"scan poses ({len(poses)}{which})",
                           zorder=4)  # fmt: skip
    if len(traj):
        handles += ax.plot(*traj[0], "o", ms=8, mfc="white", mec="black", mew=1.5,
                           label="start", zorder=5)  # fmt: skip
        handles += ax.plot(*traj[-1], "s", ms=7, mfc="black", mec="white", mew=1.0,
                           label="end", zorder=5)  # fmt: skip
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(
        f"Map of {len(poses)} scans with these parameters: "
        f"I(m) = {result.map_information:.4f} bits/cell"
    )
    # Only the artists named above: the image and the path effects have no legend entry.
    fig.legend(handles=handles, loc="outside lower center", ncols=min(len(handles), 5),
               fontsize="small")  # fmt: skip
    return fig


STAGE_TITLES = {
    "swarm": "swarm (SPSO-2011)",
    "refine": "refine (CMA-ES)",
    "spread": "spread (CMA-ES, a stretch left out)",
}
Stage = tuple[str, list[dict[str, Any]]]


TITLE_WIDTH = 100  # characters of a title line that fit the figure's width


def _fits(title: str) -> str:
    """``title`` broken into lines that fit the figure (a long one was cut at both ends)."""
    return textwrap.fill(title, TITLE_WIDTH)


def _stages(history: list[dict[str, Any]]) -> list[Stage]:
    """The history as runs of consecutive entries of one stage, in order."""
    stages: list[Stage] = []
    for h in history:
        name = h.get("stage", "swarm")
        if stages and stages[-1][0] == name:
            stages[-1][1].append(h)
        else:
            stages.append((name, [h]))
    return stages


def _series(entries: list[dict[str, Any]], key: str) -> np.ndarray:
    """``key`` of every entry; a non-finite value (a population without one valid map)
    becomes a gap rather than an infinite axis limit."""
    values = np.array([h[key] for h in entries], dtype=np.float64)
    return np.where(np.isfinite(values), values, np.nan)


def _evaluations(entries: list[dict[str, Any]]) -> np.ndarray:
    return np.array([h["evaluations"] for h in entries], dtype=np.float64)


def _no_history(ax: Axes) -> None:
    ax.text(0.5, 0.5, "no optimisation: the parameters were evaluated as given",
            ha="center", va="center", transform=ax.transAxes, color="grey")  # fmt: skip
    ax.set_xticks([])
    ax.set_yticks([])


def _objective_panel(panel: SubFigure, stages: list[Stage], objective: str) -> None:
    """Best so far and mean of the optimised objective: one axes per stage, side by side.

    Each stage scores its own scans (the refinement uses more than the swarm, and
    crispness grows with the number of end points), so a stage's values are only
    comparable within it: each gets its own y scale, and a width by its evaluations.
    """
    from matplotlib.ticker import MaxNLocator

    kind = OBJECTIVES.get(objective)
    name, unit = (kind.title, kind.axis) if kind else (objective, objective)
    own = " (each stage scores its own scans: its own y scale)" if len(stages) > 1 else ""
    panel.suptitle(_fits(f"Optimised objective: {name}, per stage{own}"), fontsize="medium")
    panel.supxlabel("objective evaluations", fontsize="medium")
    if not stages:
        ax = panel.subplots()
        _no_history(ax)
        ax.set_ylabel(unit)
        return
    spans = [float(np.ptp(_evaluations(entries))) for _, entries in stages]
    widest = max(max(spans), 1.0)
    widths = [max(s, 0.25 * widest) for s in spans]
    axes = panel.subplots(1, len(stages), squeeze=False, width_ratios=widths)[0]
    for ax, width, (stage, entries) in zip(axes, widths, stages, strict=True):
        x = _evaluations(entries)
        ax.plot(x, _series(entries, "best"), "-o", ms=2.5, color="tab:green",
                label="best so far")  # fmt: skip
        ax.plot(x, _series(entries, "mean"), "--", color="tab:orange",
                label="mean of each generation")  # fmt: skip
        ax.set_title(STAGE_TITLES.get(stage, stage), fontsize="small")
        # About 8 ticks over the panel: a narrow stage's would overlap otherwise.
        ticks = max(1, round(8 * width / sum(widths)))
        ax.xaxis.set_major_locator(
            MaxNLocator(nbins=ticks, steps=[1, 2, 5, 10], integer=True, min_n_ticks=1)
        )
        ax.grid(True, alpha=0.3)
    axes[0].set_ylabel(unit)
    # One legend for every stage's two lines, beside the x label: inside, it hides data.
    panel.legend(handles=axes[0].get_lines(), loc="outside lower right", ncols=2,
                 fontsize="small", frameon=False)  # fmt: skip


def _information_panel(panel: SubFigure, stages: list[Stage], result: CalibrationResult) -> None:
    """I(m) of the best so far over all stages: always of the reported map's scans, so
    one axis serves every stage; the stages' boundaries are marked."""
    ax = panel.subplots()
    ax.set_xlabel("objective evaluations")
    ax.set_ylabel("I(m) (bits/cell)")
    final = f"{result.map_information:.4f} bits/cell"
    if not stages:
        ax.set_title(f"I(m) of the parameters: {final}", fontsize="medium")
        _no_history(ax)
        return
    optimised = result.settings.objective == "map_information"
    why = "" if optimised else " (not optimised, so it need not rise)"
    restarts = len(result.restarts_f)
    more = f", best of {restarts} restarts" if restarts > 1 else ""
    ax.set_title(_fits(f"I(m) of the best parameters so far{why}{more}: final {final}"),
                 fontsize="medium")  # fmt: skip
    # The I(m) of the best is computed at some entries only (each is a map of the reported scans).
    entries = [h for _, run in stages for h in run if h.get("map_information") is not None]
    ax.plot(_evaluations(entries), _series(entries, "map_information"), "-o", ms=2.5,
            color="tab:blue")  # fmt: skip
    # Boundaries halfway between a stage's last entry and the next one's first; the stages'
    # short names (the panel above has the long ones) over the axes, clear of the curve.
    ends = [float(run[-1]["evaluations"]) for _, run in stages]
    starts = [float(run[0]["evaluations"]) for _, run in stages]
    edges = [(end + start) / 2 for end, start in zip(ends[:-1], starts[1:], strict=True)]
    for edge in edges:
        ax.axvline(edge, color="grey", lw=1, ls=":")
    names = ax.secondary_xaxis("top")
    names.set_xticks([starts[0], *edges], [f" {stage}" for stage, _ in stages])
    names.tick_params(length=0, labelsize="small", labelcolor="dimgrey")
    for label in names.get_xticklabels():  # from where the stage starts: a short one fits
        label.set_horizontalalignment("left")
    ax.grid(True, alpha=0.3)


def information_figure(result: CalibrationResult) -> Figure:
    """How the optimisation went (the paper's Figs. 8-9), in two panels over evaluations:
    the optimised objective per stage (best so far and mean of each generation), and
    the I(m) of the best parameters so far."""
    from matplotlib.figure import Figure

    stages = _stages(result.history)
    fig = Figure(figsize=FIGSIZE, layout="constrained")
    top, bottom = fig.subfigures(2, 1, height_ratios=[1.1, 1.0])
    _objective_panel(top, stages, result.settings.objective)
    _information_panel(bottom, stages, result)
    return fig


# --- writing ------------------------------------------------------------------------------------


def json_text(data: dict[str, Any]) -> str:
    return json.dumps(data, indent=2, allow_nan=False) + "\n"


def map_files(result: CalibrationResult) -> dict[str, bytes]:
    """map.pgm, map.yaml and map.png of a result, rendered in memory."""
    spec = result.problem.grid
    return {
        "map.pgm": pgm_bytes(map_image(result.grid_counts, spec)),
        "map.yaml": map_yaml_text(spec, "map.pgm").encode(),
        "map.png": png_bytes(map_figure(result)),
    }


def write_files(out_dir: str | Path, contents: dict[str, bytes]) -> list[Path]:
    """Create ``out_dir`` and replace each named file in it atomically; the written paths.

    Raises :class:`ReportError` (naming the path) when the directory or a file
    cannot be written. Render everything before calling, so that a rendering
    error never leaves a partial set of files.
    """
    out_dir = Path(out_dir)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ReportError(
            f"{out_dir}: cannot create the output directory: {os_reason(err)}"
        ) from None
    written = []
    for name, data in contents.items():
        path = out_dir / name
        try:
            write_bytes(path, data)
        except OSError as err:
            raise ReportError(f"{path}: cannot write: {os_reason(err)}") from None
        written.append(path)
    return written


def write_calibration(
    result: CalibrationResult, out_dir: str | Path, truth: Calibration | None = None
) -> list[Path]:
    """Write calibration.json, calibration.yaml, map.pgm, map.yaml, map.png, mi.png and the
    ROS 2 files (:func:`~floorcal.calib.ros_files.ros2_files`)."""
    contents: dict[str, bytes] = {
        "calibration.json": json_text(calibration_json(result, truth)).encode(),
        "calibration.yaml": ros_yaml_text(result.calibration, result.map_information).encode(),
        **map_files(result),
        "mi.png": png_bytes(information_figure(result)),
        **ros2_files(result.calibration),
    }
    return write_files(out_dir, contents)


# --- table --------------------------------------------------------------------------------------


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
    """'not determined (...)' for a parameter the log does not determine, else ''."""
    d = result.determination.get(name)
    if d is None or d.determined:
        return ""
    why = ("at a bound" if d.at_bound else "flat" if d.objective_drop < FLAT_DROP
           else "few stretches" if d.blocks < MIN_BLOCKS else "spread")  # fmt: skip
    return f"not determined ({why})"


def parameter_table(result: CalibrationResult, truth: Calibration | None = None) -> Table:
    """Every parameter (the paper's symbols) with its value and unit, spread (±), and with
    ``truth`` the true value and the error (mm for x/y, deg for yaw, % for Rl, Rr, l and B).
    One extra row per floor for the separation B = 1/l."""
    params = result.params
    spread = result.spread_dict()
    true_values = _truth_values(truth)
    table = Table(title=f"Calibration: I(m) = {result.map_information:.4f} bits/cell")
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
