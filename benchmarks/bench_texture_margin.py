"""How much rougher could the floors be before the default classifier misses 99 %?

The simulated floors' texture (docs/simulator.md) is our own estimate, not a
measurement, so this benchmark scales every material's ``texture`` and
``chroma`` (the relative std of its reflectance, at a point of the floor) by a
factor k, trains the default pipeline (floorcal.classify.train, default
features, the full grid) on one 350 s drive per floor (seeds 1-6) and validates
on two other drives per floor (seeds 11-16 and 21-26), all under nominal light.
k = 1 is the simulator's default; the sensor sees ~2/3 of the carpets' point
texture through its footprint, so k = 1.5 is about what it saw before the
footprint average was modelled.

Prints, per k, the chosen (C, gamma), the support vectors and the lowest
per-class precision and recall, with the class they belong to.

PYTHONPATH=host .venv/bin/python benchmarks/bench_texture_margin.py [--scales 1,1.5,2,3] [--jobs 2]
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace

import numpy as np

from bench_features import TRAIN_SEED, VALIDATION_SEEDS, dataset
from floorcal.classify.train import FloorClassifierTrainer
from floorcal.sim.colour import MATERIALS, Material


def rougher(k: float) -> dict[str, Material]:
    """Simulator overrides: every material's texture and chroma times k."""
    return {
        name: replace(m, texture=m.texture * k, chroma=m.chroma * k)
        for name, m in MATERIALS.items()
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scales", default="1,1.5,2,3", help="comma-separated factors k")
    parser.add_argument("--duration", type=float, default=350.0, help="each drive, s")
    parser.add_argument("--jobs", type=int, default=1, help="parallel grid-search fits")
    args = parser.parse_args()
    start = time.perf_counter()
    print(f"{'k':>5s} {'C':>8s} {'gamma':>10s} {'SV':>4s}  lowest precision   lowest recall")
    for k in (float(s) for s in args.scales.split(",")):
        materials = rougher(k)
        train = dataset((TRAIN_SEED,), args.duration, {}, materials)
        valid = dataset(VALIDATION_SEEDS, args.duration, {}, materials)
        trainer = FloorClassifierTrainer(n_jobs=args.jobs)
        trainer.fit(train.rgbc, train.labels)
        e = trainer.evaluate(valid.rgbc, valid.labels)
        p = trainer.best_params_
        worst_p, worst_r = int(np.nanargmin(e.precision)), int(np.argmin(e.recall))
        print(
            f"{k:5g} {p['C']:8g} {p['gamma']:10g} {trainer.n_support_vectors_:4d}"
            f"  {100 * e.precision[worst_p]:5.1f} % {e.labels[worst_p]:<11s}"
            f"  {100 * e.recall[worst_r]:5.1f} % {e.labels[worst_r]}",
            flush=True,
        )
    print(f"total {time.perf_counter() - start:.0f} s")


if __name__ == "__main__":
    main()
