"""Looking for each laser's time offset before the search (the default preset's first step).

A laser's scans are stamped when its driver gets them, not when they were measured: a
USB laser's scan arrives tens of milliseconds after its sweep, and a program that writes
the encoders and the scan on one line stamps both when it reads the line. Such an offset
turns every turn of the robot into a rotation of the scans, which no other parameter can
undo. For every laser whose config gives no ``time_offset`` bounds, :func:`scan_offsets`
evaluates the objective along the laser's time offset at the nominal parameters (every
other laser at its stamps), every :data:`COARSE_STEP` over +-``half_width`` and then every
:data:`FINE_STEP` around the best: a few hundred evaluations on the search's scans, well
under a second. An offset is *found* when its peak lies more than :data:`FOUND_OFFSET`
from the stamps and raises the objective by more than :data:`FOUND_GAIN`; the calibration
then searches it within :data:`SEARCH_HALF_WIDTH` of the peak, and reports what it found
either way (:class:`OffsetScan`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from floorcal.robot.calibration import TIME_OFFSET

if TYPE_CHECKING:
    from floorcal.calib.objectives import Objective

COARSE_STEP = 0.010  # s: a tenth of a 10 Hz laser's scan period
FINE_STEP = 0.001  # s, around the coarse peak
# Measured (docs/calibration.md, "What the default does on its own"): on simulated
# closed-room drives whose stamps are exact, the peak at the nominal parameters lies
# within 15 ms of the stamps (the nominal wheels' errors move it) and gains up to 0.26 %;
# a corridor laser 30 ms late peaks at -38 ms and gains 0.65 %, the real rover's
# -0.155 s gains 5-8 %. Both limits must be passed: a peak on a flat curve is no offset.
FOUND_OFFSET = 0.020  # s
FOUND_GAIN = 0.001  # relative rise of the objective over the stamps as they are
SEARCH_HALF_WIDTH = 0.05  # s either side of the peak: the nominal wheels move it this little


@dataclass(frozen=True)
class OffsetScan:
    """What the scan along one laser's time offset found."""

    laser: str
    peak: float  # s, where the objective is highest along the offset
    gain: float  # its relative rise there over the stamps as they are (offset 0)
    half_width: float  # s, the scan ran over +-half_width

    @property
    def found(self) -> bool:
        return abs(self.peak) > FOUND_OFFSET and self.gain > FOUND_GAIN

    @property
    def bounds(self) -> tuple[float, float] | None:
        """The bounds the calibration searches the offset within, when it was found."""
        if not self.found:
            return None
        return (self.peak - SEARCH_HALF_WIDTH, self.peak + SEARCH_HALF_WIDTH)

    def describe(self) -> str:
        """One line: what was found and what the calibration does with it."""
        peak = f"the objective peaks at {1000 * self.peak:+.0f} ms ({100 * self.gain:+.2g} %)"
        if self.found:
            lo, hi = self.bounds or (0.0, 0.0)
            return (f"{self.laser}: time offset found ({peak}); calibrated within "
                    f"[{1000 * lo:+.0f}, {1000 * hi:+.0f}] ms")  # fmt: skip
        return (f"{self.laser}: no time offset found ({peak}; found needs a peak over "
                f"{1000 * FOUND_OFFSET:.0f} ms from the stamps and a gain over "
                f"{100 * FOUND_GAIN:g} %): its stamps are used as they are")

    def as_dict(self) -> dict[str, Any]:
        """calibration.json's ``time_offset_scan`` entry of the laser."""
        return {"peak": self.peak, "gain": self.gain, "found": self.found,
                "half_width": self.half_width, "bounds": self.bounds}  # fmt: skip


def scan_offsets(
    objective: Objective, nominal: np.ndarray, names: Sequence[str], lasers: Sequence[str],
    half_width: float,
) -> list[OffsetScan]:  # fmt: skip
    """Scan ``objective`` along the time offset of every laser of ``lasers``, one at a time
    in their order, from the vector ``nominal`` (its time offsets 0) with the offsets found
    so far at their peaks (one laser's offset blurs the map the next is scanned on);
    ``names`` are the vector's parameter names (LASER.time_offset among them, with bounds
    of at least +-``half_width``)."""
    out = []
    nominal = np.array(nominal, dtype=np.float64)
    coarse = np.arange(-half_width, half_width + 0.5 * COARSE_STEP, COARSE_STEP)
    for laser in lasers:
        k = list(names).index(f"{laser}.{TIME_OFFSET}")

        def values(offsets: np.ndarray, k: int = k) -> np.ndarray:
            xs = np.tile(nominal, (len(offsets), 1))
            xs[:, k] = offsets
            return np.asarray(objective(xs), dtype=np.float64).reshape(-1)

        at_coarse = values(coarse)
        best = float(coarse[int(np.nanargmax(at_coarse))])
        fine = best + np.arange(-COARSE_STEP, COARSE_STEP + 0.5 * FINE_STEP, FINE_STEP)
        fine = fine[np.abs(fine) <= half_width]
        at_fine = values(np.concatenate([fine, [0.0]]))
        at_zero = at_fine[-1]
        peak = int(np.nanargmax(at_fine[:-1]))
        gain = (at_fine[peak] - at_zero) / abs(at_zero) if at_zero else 0.0
        scan = OffsetScan(laser, float(fine[peak]), float(gain), half_width)
        if scan.found:
            nominal[k] = scan.peak
        out.append(scan)
    return out
