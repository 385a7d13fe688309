"""Cost of one objective evaluation at the paper's workload and at the default's.

Also thinness, and crispness with the lasers' time offsets calibrated, on the
default's refinement scans.

Paper workload: a 350 s paper-like simulated session, every 100th scan of each
of the two lasers (35 scan times x 2 lasers), 2.5 cm grid, the virtual
projection with 1024 virtual beams. Target (issue: paper preset speed): one
I(m) evaluation in 3 ms or less on the 2-core machine, all cores. Each figure
is the best and the median of ``ROUNDS`` rounds of ``CALLS`` evaluations; the
breakdown (one thread) times the robot poses and the virtual scans alone, the
rest is tracing the beams and summing I(m). The machine's load average is
printed: other work on it slows every figure.
Run: python benchmarks/bench_objective.py
"""

from __future__ import annotations

import os
import statistics
import time
import warnings
from collections.abc import Callable
from dataclasses import replace

import numba
import numpy as np

from floorcal.calib.config import load_robot_config, settings_for
from floorcal.calib.crispness import CrispnessObjective
from floorcal.calib.engine import Calibrator
from floorcal.calib.geometry import scan_poses
from floorcal.calib.grid import unpack
from floorcal.calib.objective import MapObjective
from floorcal.calib.params import truth_of
from floorcal.calib.problem import build_problem
from floorcal.calib.thinness import ThinnessObjective
from floorcal.sim import SimConfig, simulate

CRISP_TARGET_MS = 4.0  # the default's refinement workload, all cores
ROUNDS = 9
CALLS = 40
TARGET_MS = 3.0  # the paper's workload, all cores


def timings(fn: Callable[[], object], rounds: int = ROUNDS, calls: int = CALLS) -> list[float]:
    """Mean time per call (s) of each of ``rounds`` rounds of ``calls`` calls."""
    fn()
    times = []
    for _ in range(rounds):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        times.append((time.perf_counter() - t0) / calls)
    return times


def best_of(fn: Callable[[], object], repeats: int = 5, inner: int = 40) -> float:
    """Best mean time of ``inner`` calls over ``repeats`` rounds, in seconds per call."""
    return min(timings(fn, repeats, inner))


@numba.njit(parallel=True, cache=True)
def _stream(src: np.ndarray, dst: np.ndarray) -> None:
    for i in numba.prange(src.shape[0]):
        dst[i] = src[i] * 1.000001


def memory_bandwidth(megabytes: int = 512) -> float:
    """Bytes a second this machine reads and writes streaming through arrays much larger
    than its caches, on all threads (the best of 5)."""
    src = np.ones(megabytes * 2**20 // 4, dtype=np.float32)
    dst = np.zeros_like(src)
    _stream(src, dst)
    best = min(timings(lambda: _stream(src, dst), rounds=5, calls=1))
    return 2 * src.nbytes / best


def crispness_bytes(objective: CrispnessObjective) -> float:
    """Bytes one crispness evaluation loads and stores: for each beam, its end point read
    (2 float32), and in the splat pass 4 reads of the other slot, 4 reads and 4 writes of
    its own (float32) and its cell index written (int32); in the pass that takes it off,
    its cell index read and 4 cells read and zeroed (every end point lands on the grid,
    which holds the scans for every corner of the bounds)."""
    beams = objective.problem.scans.ranges.size
    return beams * (8 + 4 * 4 + 8 * 4 + 4 + 4 + 8 * 4)


def ms(times: list[float]) -> str:
    return f"best {1e3 * min(times):.2f} ms, median {1e3 * statistics.median(times):.2f} ms"


def breakdown(objective: MapObjective, x: np.ndarray) -> str:
    """One thread: the robot poses, the virtual scans, and the rest of an evaluation."""
    wheel, laser = objective.rows(x)
    args = objective.pose_args()
    poses = min(timings(lambda: scan_poses(wheel, laser, args)))
    # virtual_scans computes the poses twice: for the tables and for their reference poses.
    tables = min(timings(lambda: objective.virtual_scans(x))) - 2 * poses
    whole = min(timings(lambda: objective.information(x)))
    return (f"poses {1e3 * poses:.2f} ms, virtual scans {1e3 * tables:.2f} ms, "
            f"tracing and I(m) {1e3 * (whole - poses - tables):.2f} ms")  # fmt: skip


def main() -> None:
    session = simulate(SimConfig.default(), seed=1)
    truth = truth_of(session)
    assert truth is not None
    robot = load_robot_config(None)
    paper = settings_for("paper", robot)
    cores = numba.config.NUMBA_NUM_THREADS
    print(f"machine: {cores} cores (numba threads), load average {os.getloadavg()[0]:.2f}")
    for projection in ("virtual", "rays"):
        problem = build_problem(session, robot, replace(paper, projection=projection))
        x = problem.space.vector(truth)
        n_free, n_occ = unpack(MapObjective(problem).map(x), problem.grid)
        visits = int(n_free.sum() + n_occ.sum())
        scan_times = len(np.unique(problem.scans.group))
        print(f"I(m) {projection}: {scan_times} scan times x {len(problem.space.lasers)} lasers, "
              f"{problem.grid.width}x{problem.grid.height} grid, {visits / 1e6:.2f} M cell "
              "updates")  # fmt: skip
        for threads in (1, cores):
            numba.set_num_threads(threads)
            objective = MapObjective(problem, threads=threads)
            times = timings(lambda objective=objective, x=x: objective.information(x))
            targeted = projection == "virtual" and threads == cores
            target = f" (target {TARGET_MS:g} ms)" if targeted else ""
            print(f"  {threads} thread(s): {ms(times)} per evaluation (wall){target}")
        if projection == "virtual":
            numba.set_num_threads(1)
            print(f"  1 thread, best: {breakdown(MapObjective(problem, threads=1), x)}")
    numba.set_num_threads(cores)
    default = settings_for("default", robot)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        refine = Calibrator(robot, default).prepare(session).refinement()
    x = refine.space.vector(truth)
    crisp = CrispnessObjective(refine)
    batch = np.tile(x, (12, 1))  # about one CMA-ES population
    t = best_of(lambda: crisp(batch), repeats=5, inner=5) / len(batch)
    per_scan = len(refine.scans) // len(refine.space.lasers)
    print(
        f"crispness (default refinement: {per_scan} scans a laser, every "
        f"{default.beam_step}nd beam, {refine.scans.ranges.size} end points, "
        f"{crisp.windows} windows): {1e3 * t:.2f} ms/evaluation wall on {cores} cores "
        f"(target {CRISP_TARGET_MS:g} ms)"
    )
    touched = crispness_bytes(crisp)
    bandwidth = memory_bandwidth()
    bound = touched / bandwidth
    print(f"  bytes it touches: {touched / 1e6:.1f} MB an evaluation (every load and store of "
          f"its arrays); the machine's memory moves {bandwidth / 1e9:.1f} GB/s (streaming "
          f"read + write, {cores} threads): {1e3 * bound:.2f} ms; the evaluation takes "
          f"{t / bound:.2f}x that (target within 3x)")  # fmt: skip
    thin = ThinnessObjective(replace(refine, settings=replace(refine.settings,
                                                              objective="thinness")))
    t = best_of(lambda: thin(batch), repeats=3, inner=5) / len(batch)
    print(f"thinness (the same scans, {thin.resolution:g} m cells): {1e3 * t:.2f} ms/evaluation "
          f"wall on {cores} cores")  # fmt: skip
    # A time offset to calibrate: every wheel sample is integrated, not only the scans'.
    timed = load_robot_config(None)
    timed.lasers = {j: {**b, "time_offset": (-0.1, 0.1)} for j, b in timed.lasers.items()}
    shifted = build_problem(session, timed, replace(default, scan_step=default.refine_scan_step))
    xs = np.tile(shifted.space.vector(truth), (15, 1))
    xs[:, shifted.space.time_slice] = 0.01
    crisp = CrispnessObjective(shifted)
    t = best_of(lambda: crisp(xs), repeats=3, inner=5) / len(xs)
    print(f"crispness with both lasers' time offsets calibrated ({len(shifted.dphi)} wheel "
          f"intervals integrated per evaluation): {1e3 * t:.2f} ms/evaluation wall")  # fmt: skip


if __name__ == "__main__":
    main()
