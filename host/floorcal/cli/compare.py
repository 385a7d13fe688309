"""``floorcal compare A.json B.json``: consistency S(i) of two calibrations (eq. 10)."""

from __future__ import annotations

import argparse

from floorcal.calib.config import ConfigError
from floorcal.cli.console import make_console


def consistency(a: float, b: float) -> float:
    """S(i) = |p1 - p2| / ((p1 + p2) / 2), eq. 10 (as a fraction)."""
    mean = 0.5 * (a + b)
    return abs(a - b) / abs(mean) if mean != 0 else float("inf")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "compare",
        help="consistency S(i) of every parameter between two calibration.json files",
        description="The consistency S(i) = |p1 - p2| / ((p1 + p2) / 2) (the paper's eq. 10) "
        "of every parameter the two calibration files share.",
    )
    p.add_argument("first", metavar="A.json")
    p.add_argument("second", metavar="B.json")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from rich.table import Table

    from floorcal.robot.calibration import read_calibration

    a = read_calibration(args.first).flat()
    b = read_calibration(args.second).flat()
    shared = [k for k in a if k in b]
    if not shared:
        raise ConfigError(f"{args.first} and {args.second} share no parameter")
    table = Table(title="consistency S(i) (eq. 10)")
    for column in ("parameter", args.first, args.second, "S(i) %"):
        table.add_column(column, justify="left" if column == "parameter" else "right")
    worst = 0.0
    for k in shared:
        si = consistency(a[k], b[k])
        worst = max(worst, si)
        table.add_row(k, f"{a[k]:.6f}", f"{b[k]:.6f}", f"{100 * si:.3f}")
    console = make_console()
    console.print(table)
    console.print(f"max S(i) = {100 * worst:.3f} % over {len(shared)} parameters")
    only = sorted(set(a) ^ set(b))
    if only:
        console.print(f"not in both: {', '.join(only)}")
    return 0
