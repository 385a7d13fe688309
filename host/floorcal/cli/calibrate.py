"""``floorcal calibrate LOG.mcap``: odometry per floor and laser poses from one drive."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING, Any

from floorcal.calib.config import (
    DEFAULT_PRESET,
    PRESETS,
    ConfigError,
    all_fixed_message,
    built_in_configs,
    built_in_name,
)
from floorcal.cli.args import non_negative_int, positive_int
from floorcal.cli.console import make_console
from floorcal.cli.outputs import Outputs
from floorcal.log.schemas import FLOOR_CLASS, JOINT_STATE, LASER_SCAN

if TYPE_CHECKING:  # the engine compiles its kernels on import: loaded by run(), not --help
    from rich.console import Console

    from floorcal.calib.config import CalibrationSettings, RobotConfig
    from floorcal.calib.engine import CalibrationResult
    from floorcal.log.session import Session
    from floorcal.robot.calibration import Calibration

CALIBRATION_TYPES = (JOINT_STATE, LASER_SCAN, FLOOR_CLASS)  # not the colour samples
RESULT_FILES = ("calibration.json", "calibration.yaml", "map.pgm", "map.yaml", "map.png", "mi.png")


def add_calibration_options(p: argparse.ArgumentParser) -> None:
    """Options shared by ``calibrate`` and ``demo``."""
    p.add_argument(
        "--preset",
        choices=sorted(PRESETS),
        default=DEFAULT_PRESET,
        help="'paper': the paper's settings exactly; 'default': the measured best, which "
        "finds each laser's time offset and chooses crispness or thinness on its own "
        f"(default {DEFAULT_PRESET})",
    )
    p.add_argument("--seed", type=non_negative_int, help="optimiser seed (default 0)")
    p.add_argument("--threads", type=positive_int, help="threads (default: all cores)")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override one calibration setting (docs/robot_config.md), e.g. --set scan_step=50",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")


class _ListConfigs(argparse.Action):
    """``--list-configs``: every built-in robot config's name and what it is, then exit 0
    (like --help, so no LOG or --out is needed)."""

    def __init__(self, option_strings: list[str], dest: str, **kwargs: Any) -> None:
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS, **kwargs)

    def __call__(self, parser: argparse.ArgumentParser, *_: Any) -> None:
        configs = built_in_configs()
        width = max(map(len, configs))
        for name, what in configs.items():
            print(f"{name:{width}}  {what}")
        parser.exit(0)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "calibrate",
        help="calibrate the odometry of each floor and the laser poses from a session log",
        description=(
            "Calibrate wheel radii and wheel separation per floor region and the pose of "
            "every laser, by maximising the quality of the map the scans build. Writes "
            "calibration.json, calibration.yaml, map.pgm/map.yaml, map.png, mi.png and, "
            "for ROS 2, lasers.launch.py, lasers.urdf.xacro and diff_drive_FLOOR.yaml."
        ),
    )
    p.add_argument("log", metavar="LOG.mcap", help="session log")
    p.add_argument(
        "--config",
        metavar="ROBOT.yaml|NAME",
        help="robot config: a YAML file, or a built-in config's name (--list-configs); a file "
        "that exists wins over a name (default: the built-in robot, default_robot)",
    )
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    p.add_argument("--force", action="store_true", help="replace results already in DIR")
    p.add_argument(
        "--list-configs",
        action=_ListConfigs,
        help="list the built-in robot configs (name and what it is) and exit",
    )
    add_calibration_options(p)
    p.set_defaults(func=run)


def _overrides(args: argparse.Namespace) -> dict[str, Any]:
    import yaml

    values: dict[str, Any] = {}
    for item in args.set:
        key, sep, text = item.partition("=")
        if not sep or not key:
            raise ConfigError(f"--set {item!r}: expected KEY=VALUE")
        values[key.strip()] = yaml.safe_load(text)
    if args.seed is not None:
        values["seed"] = args.seed
    if args.threads is not None:
        values["threads"] = args.threads
    return values


def result_outputs(out: Path, force: bool, also: tuple[str, ...] = ()) -> Outputs:
    """The result folder's files (``also``: the command's own others): earlier results
    are kept unless asked, since they may be the user's only copy."""
    from floorcal.calib.ros_files import LAUNCH_FILE, URDF_FILE

    outputs = Outputs(ConfigError, force)
    outputs.folder("output folder", out, (*also, *RESULT_FILES, LAUNCH_FILE, URDF_FILE))
    return outputs


def load_settings(
    args: argparse.Namespace, config_path: str | None
) -> tuple[RobotConfig, CalibrationSettings]:
    """The robot config and the settings, checked before any log is read."""
    from floorcal.calib.config import load_robot_config, settings_for

    config = load_robot_config(config_path)
    if config.all_fixed():  # whatever the log's floors: refused before it is read
        raise ConfigError(all_fixed_message(config.source, getattr(args, "log", "LOG.mcap")))
    return config, settings_for(args.preset, config, _overrides(args))


def calibrate_session(
    session: Session,
    config: RobotConfig,
    settings: CalibrationSettings,
    args: argparse.Namespace,
    console: Console,
) -> CalibrationResult:
    """Run the calibrator with a progress bar, printing warnings as single lines.

    Ctrl-C during its stages gives the interrupted result (``result.interrupted``: the
    best parameters so far, no spread) for the caller to write; see :func:`finish`."""
    import warnings

    from floorcal.calib.engine import CalibrationInterrupted, Calibrator
    from floorcal.calib.problem import CalibrationWarning
    from floorcal.cli.progress import CalibrationProgressBar

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", CalibrationWarning)
        try:
            with CalibrationProgressBar(console, enabled=not args.quiet) as bar:
                result = Calibrator(config, settings, progress=bar).fit(session)
        except CalibrationInterrupted as stop:
            result = stop.result
    for w in caught:
        if w.category is CalibrationWarning:
            console.print(f"[yellow]warning:[/yellow] {w.message}")
    return result


def show_result(
    result: CalibrationResult, console: Console, truth: Calibration | None = None
) -> None:
    from floorcal.calib.result_file import parameter_table

    console.print(parameter_table(result, truth))
    for line in result_lines(result):
        console.print(line, markup=False, highlight=False)


def result_lines(result: CalibrationResult) -> list[str]:
    """The figures of the result next to the nominal parameters', each named."""
    from floorcal.calib.result_file import report_map_description

    m = report_map_description(result)
    lines = [
        f"interrupted (Ctrl-C) during the {result.interrupted_stage} stage: the best parameters "
        "evaluated so far, with no spread and no checks of what the log determines"
    ] if result.interrupted else []
    lines += [
        f"I(m) of the map of every {m['scan_step']}th scan ({m['scans']} scans, each beam from "
        f"its laser): nominal {result.nominal_map_information:.4f}, calibrated "
        f"{result.map_information:.4f} bits/cell"
    ]
    if result.history:  # an optimisation, not fixed parameters
        lines.append(f"{result.settings.objective} (the optimised objective): nominal "
                     f"{result.nominal_objective_value:.6g}, calibrated "
                     f"{result.objective_value:.6g}")  # fmt: skip
    choice = result.checks.get("objective_choice", {})
    if choice.get("by") == "measurement":
        lines.append(f"objective chosen: {choice['reason']}")
    lines += [scan.describe() for scan in result.time_offset_scans]
    if result.undetermined:
        lines.append(f"not determined by this log: {', '.join(result.undetermined)}")
    lines.append(f"{result.evaluations} evaluations over all stages, {result.elapsed_s:.1f} s")
    return lines


def write_results(
    result: CalibrationResult, out: Path, truth: Calibration | None, console: Console
) -> None:
    """The result files, the table on stdout, and what was written on stderr."""
    from floorcal.calib.output import write_calibration

    written = write_calibration(result, out, truth=truth)
    show_result(result, make_console(), truth)
    console.print(f"wrote {', '.join(str(p) for p in written)}", markup=False)


def finish(
    result: CalibrationResult, out: Path, truth: Calibration | None, console: Console,
    command: str,
) -> int:  # fmt: skip
    """Write the result (:func:`write_results`) and give the exit status: 0, or for a run
    Ctrl-C stopped 130 with one line saying what was written (a second Ctrl-C while
    writing stops the command as usual)."""
    write_results(result, out, truth, console)
    if not result.interrupted:
        return 0
    console.print(f"floorcal {command}: interrupted: wrote the best parameters so far to "
                  f"{out} (no spread)", markup=False, highlight=False)  # fmt: skip
    return 130


def run(args: argparse.Namespace) -> int:
    from floorcal.calib.params import truth_of
    from floorcal.log.mcap_io import read_session

    out = Path(args.out)
    outputs = result_outputs(out, args.force)
    outputs.input("the input log", args.log)
    if args.config is not None and built_in_name(args.config) is None:  # a file, not a name
        outputs.input("the robot config", args.config)
    outputs.check()
    config, settings = load_settings(args, args.config)
    console = make_console(stderr=True)
    session = read_session(args.log, types=CALIBRATION_TYPES)
    result = calibrate_session(session, config, settings, args, console)
    return finish(result, out, truth_of(session), console, "calibrate")
