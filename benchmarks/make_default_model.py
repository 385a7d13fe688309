"""Reproduce models/floor6.onnx and floor6.h, the default floor model, from simulated drives.

Runs exactly these commands (docs/classifier.md), in-process:

    floorcal simulate --floor carpet1 --seed 1 --out LOGS/train_carpet1.mcap --force
    floorcal simulate --floor carpet1 --seed 11 --out LOGS/valid_carpet1.mcap --force
    ... the same for lino (seeds 2, 12), carpet2 (3, 13), marble (4, 14),
    carpet3 (5, 15) and blue_rubber (6, 16), then
    floorcal train LOGS/train_carpet1.mcap ... LOGS/train_blue_rubber.mcap \\
        --validate LOGS/valid_carpet1.mcap ... LOGS/valid_blue_rubber.mcap \\
        --out models/floor6.onnx --report LOGS/report --force
    floorcal export models/floor6.onnx --force

The floors are in the paper's order (class ids 0-5: carpet1, lino, carpet2,
marble, carpet3, blue_rubber); every drive is 350 s (the simulator's default).

PYTHONPATH=host .venv/bin/python benchmarks/make_default_model.py [--logs DIR] [--out PATH]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

from floorcal.cli import export, simulate, train
from floorcal.sim import MATERIAL_NAMES

ROOT = Path(__file__).resolve().parents[1]
TRAIN_SEED, VALIDATION_SEED = 1, 11  # floor i (0-based, paper order) gets seed + i


def floorcal(*argv: str) -> None:
    """One floorcal command line (built from the command modules' own parsers)."""
    parser = argparse.ArgumentParser(prog="floorcal")
    sub = parser.add_subparsers(dest="command")
    for module in (simulate, train, export):
        module.register(sub)
    print("$ floorcal " + " ".join(argv), flush=True)
    args = parser.parse_args(list(argv))
    status = args.func(args)
    if status:
        sys.exit(status)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--logs", type=Path, help="keep the simulated logs here (default: temp)")
    parser.add_argument("--out", type=Path, default=ROOT / "models" / "floor6.onnx")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        logs = args.logs or Path(tmp)
        logs.mkdir(parents=True, exist_ok=True)
        train_logs, valid_logs = [], []
        for i, floor in enumerate(MATERIAL_NAMES):
            for seed, kind, into in (
                (TRAIN_SEED + i, "train", train_logs),
                (VALIDATION_SEED + i, "valid", valid_logs),
            ):
                log = logs / f"{kind}_{floor}.mcap"
                floorcal("simulate", "--floor", floor, "--seed", str(seed), "--out", str(log),
                         "--force")  # fmt: skip
                into.append(str(log))
        floorcal(
            "train", *train_logs, "--validate", *valid_logs,
            "--out", str(args.out), "--report", str(logs / "report"), "--force",
        )  # fmt: skip
        floorcal("export", str(args.out), "--force")


if __name__ == "__main__":
    main()
