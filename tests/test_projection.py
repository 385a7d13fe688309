"""Where the objectives put the beams (docs/method.md, eqs 6-7, "Rays" and "Crispness").

A beam of laser j ends, in the robot frame, at the laser's origin (x_j, y_j) plus
the beam rotated by th_j. These tests build a room of known geometry, let the robot
spin on the spot with two lasers mounted off its axle, and check that every
projection (the I(m) map's ``rays`` and ``virtual``, and the crispness) puts the
walls where they are, and only with the true laser poses; then that on a
simulated drive every objective prefers the true laser x over a wrong one.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from floorcal.calib.config import RobotConfig, load_robot_config, settings_for
from floorcal.calib.crispness import CrispnessObjective
from floorcal.calib.geometry import beam_end, laser_frame
from floorcal.calib.grid import unpack
from floorcal.calib.objective import MapObjective
from floorcal.calib.problem import CalibrationWarning, Problem, build_problem
from floorcal.log.session import LaserScans, Session, WheelData
from floorcal.sim import SimConfig, simulate

# The room: walls at x = +-WALL_X, y = +-WALL_Y (m), on the centres of 2.5 cm cells.
WALL_X = 2.0125
WALL_Y = 1.5125
RADIUS = 0.1  # m, both wheels
INV_SEPARATION = 2.5  # 1/m
# Two lasers well off the axle: (x, y, yaw) in the robot frame.
LASERS = {"front": (0.3, -0.1, 0.2), "back": (-0.25, 0.12, 2.9)}
STEP = 2 * math.pi / 1024  # the URG's beam step
BEAMS = 681


def _ranges(ox: float, oy: float, heading: np.ndarray) -> np.ndarray:
    """Distance from (ox, oy) inside the room to its walls along each heading."""
    c, s = np.cos(heading), np.sin(heading)
    with np.errstate(divide="ignore"):
        tx = np.where(c > 0, (WALL_X - ox) / c, (-WALL_X - ox) / c)
        ty = np.where(s > 0, (WALL_Y - oy) / s, (-WALL_Y - oy) / s)
    return np.minimum(np.abs(tx), np.abs(ty))


def spin_session() -> Session:
    """The robot turns once on the spot at the room's centre in 5 s; both lasers scan at
    10 Hz, at the same stamps (the projection, not the timing, is under test)."""
    wheel_t = np.arange(0.0, 5.3, 0.02)
    turn = 2 * math.pi / 5.0  # rad/s
    # dth = (dphi_r Rr - dphi_l Rl) l with dphi_r = -dphi_l: each wheel turns th / (2 R l).
    wheel = turn * wheel_t / (2 * RADIUS * INV_SEPARATION)
    wheels = WheelData(wheel_t, np.c_[-wheel, wheel])
    scan_t = 0.1 + 0.1 * np.arange(50)
    bearings = (np.arange(BEAMS) - 340) * STEP
    lasers = {}
    for name, (lx, ly, lyaw) in LASERS.items():
        rows = []
        for t in scan_t:
            th = turn * t
            ox = math.cos(th) * lx - math.sin(th) * ly
            oy = math.sin(th) * lx + math.cos(th) * ly
            rows.append(_ranges(ox, oy, th + lyaw + bearings))
        lasers[name] = LaserScans(name, scan_t.copy(), np.array(rows, dtype=np.float32),
                                  -340 * STEP, STEP, 0.02, 5.6)  # fmt: skip
    return Session(wheels, lasers, source="spinning robot")


def spin_robot() -> RobotConfig:
    wheel = {"left_radius": (0.09, 0.11), "right_radius": (0.09, 0.11),
             "inv_separation": (2.4, 2.6)}  # fmt: skip
    lasers = {
        name: {"x": (lx - 0.05, lx + 0.05), "y": (ly - 0.05, ly + 0.05),
               "yaw": (lyaw - 0.1, lyaw + 0.1)}
        for name, (lx, ly, lyaw) in LASERS.items()
    }  # fmt: skip
    return RobotConfig(wheel, {}, lasers, {}, "spinning robot")


TRUTH = np.array([RADIUS, RADIUS, INV_SEPARATION, *LASERS["front"], *LASERS["back"]])


@pytest.fixture(scope="module")
def spin() -> Session:
    return spin_session()


def spin_problem(session: Session, **overrides: object) -> Problem:
    robot = spin_robot()
    settings = settings_for("paper", robot, {"scan_step": 5, **overrides})
    problem = build_problem(session, robot, settings)
    assert problem.space.names[3:6] == ["front.x", "front.y", "front.yaw"]
    return problem


def moved(x: np.ndarray, index: int, by: float) -> np.ndarray:
    out = x.copy()
    out[index] += by
    return out


def test_laser_frame_and_beam_end_follow_eqs_6_and_7() -> None:
    lx, ly, lyaw = 0.3, -0.1, 0.2
    # In the robot frame (body at the origin): eqs 6-7 for a beam of range r at bearing a.
    r, a = 1.7, 0.35
    ox, oy, c, s = laser_frame(0.0, 0.0, 0.0, lx, ly, lyaw)
    assert (ox, oy) == pytest.approx((lx, ly))
    bx, by = beam_end(ox, oy, c, s, r, math.cos(a), math.sin(a))
    ex, ey = r * math.cos(lyaw + a) + lx, r * math.sin(lyaw + a) + ly
    assert (bx, by) == pytest.approx((ex, ey), abs=1e-12)
    assert math.hypot(bx, by) == pytest.approx(math.hypot(ex, ey))  # eq 6
    assert math.atan2(by, bx) == pytest.approx(math.atan2(ey, ex))  # eq 7
    # On a robot at (1, 2) heading +90 degrees the laser sits at (1 - ly, 2 + lx).
    ox, oy, c, s = laser_frame(1.0, 2.0, math.pi / 2, lx, ly, lyaw)
    assert (ox, oy) == pytest.approx((1.0 - ly, 2.0 + lx))
    assert (c, s) == pytest.approx((math.cos(math.pi / 2 + lyaw), math.sin(math.pi / 2 + lyaw)))
    bx, by = beam_end(ox, oy, c, s, r, math.cos(a), math.sin(a))
    assert (bx, by) == pytest.approx((1.0 - ly + r * math.cos(math.pi / 2 + lyaw + a),
                                      2.0 + lx + r * math.sin(math.pi / 2 + lyaw + a)))  # fmt: skip


def _wall_distance(xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """Distance of points inside the room from its nearest wall (negative outside)."""
    return np.minimum(WALL_X - np.abs(xs), WALL_Y - np.abs(ys))


def _cells(problem: Problem, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Centres (x, y) of the grid cells where ``mask`` (height, width) is true."""
    spec = problem.grid
    rows, cols = np.nonzero(mask)
    return spec.x0 + (cols + 0.5) * spec.resolution, spec.y0 + (rows + 0.5) * spec.resolution


@pytest.mark.parametrize("projection", ["rays", "virtual"])
def test_the_map_puts_the_walls_where_they_are(spin: Session, projection: str) -> None:
    problem = spin_problem(spin, projection=projection)
    objective = MapObjective(problem)
    res = problem.grid.resolution
    walls = np.round(2 * (WALL_X + WALL_Y) / res) * 2  # cells on the walls, corners once
    n_free, n_occ = unpack(objective.map(TRUTH), problem.grid)
    # The occupied cells are exactly the cells the walls run through ...
    off = np.abs(_wall_distance(*_cells(problem, n_occ > 0)))
    assert off.max() < 0.5 * res, f"{projection}: a hit {off.max() * 100:.1f} cm off the walls"
    assert len(off) == walls, f"{projection}: {len(off)} occupied cells, the walls have {walls}"
    # ... and the free ones fill the room inside them.
    inside = _wall_distance(*_cells(problem, n_free > 0))
    assert inside.min() > -0.5 * res
    assert len(inside) > 0.95 * (2 * WALL_X / res - 1) * (2 * WALL_Y / res - 1)
    # Lasers 2 cm off their place put hits off the walls: the check above has teeth.
    for index in (3, 4):
        _, n_occ = unpack(objective.map(moved(TRUTH, index, 0.02)), problem.grid)
        assert np.abs(_wall_distance(*_cells(problem, n_occ > 0))).max() > 0.5 * res


@pytest.mark.parametrize("projection", ["rays", "virtual"])
@pytest.mark.parametrize(("index", "name"), [(3, "front.x"), (4, "front.y"), (6, "back.x"),
                                             (7, "back.y")])  # fmt: skip
def test_map_information_is_best_at_the_true_laser_position(
    spin: Session, projection: str, index: int, name: str
) -> None:
    problem = spin_problem(spin, projection=projection)
    assert problem.space.names[index] == name
    objective = MapObjective(problem)
    best = objective.information(TRUTH)
    for by in (-0.02, 0.02):
        assert objective.information(moved(TRUTH, index, by)) < best - 1e-3, (name, by)


@pytest.mark.parametrize("index", range(3, 9))
def test_crispness_peaks_at_the_true_laser_pose(spin: Session, index: int) -> None:
    """Splat cells of 2.5 mm put every wall on a row of cell corners: with the true pose
    all hits land there, one step (5 mm, or 5 mrad) off spreads them over two rows."""
    problem = spin_problem(spin, objective="crispness", crisp_resolution=0.0025)
    name = problem.space.names[index]
    objective = CrispnessObjective(problem)
    offsets = np.linspace(-0.03, 0.03, 13)  # m, or rad for a yaw
    values = objective(np.array([moved(TRUTH, index, by) for by in offsets]))
    assert int(np.argmax(values)) == 6, (name, values)
    assert values[6] > 1.5 * max(values[5], values[7]), (name, values)


# -- a simulated drive ------------------------------------------------------------------


@pytest.fixture(scope="module")
def drive() -> Session:
    config = SimConfig.default()
    config.duration = 90.0
    return simulate(config, seed=5)


@pytest.mark.parametrize(
    ("preset", "overrides", "drop"),
    [
        ("default", {"objective": "crispness"}, 0.05),  # crispness, one of the default's
        ("paper", {}, 5e-4),  # I(m), virtual scan
        ("paper", {"projection": "rays"}, 5e-4),  # I(m), rays
    ],
    ids=["crispness", "map-information-virtual", "map-information-rays"],
)
def test_the_objectives_prefer_the_true_laser_x_on_a_drive(
    drive: Session, preset: str, overrides: dict[str, object], drop: float
) -> None:
    """Either laser 1.5 cm off in x lowers the objective by at least ``drop`` (relative;
    measured on 90 s drives of seeds 5, 1, 3: crispness by 12 % or more, I(m) by 0.19 %
    or more)."""
    robot = load_robot_config(None)
    settings = settings_for(preset, robot, overrides)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CalibrationWarning)
        problem = build_problem(drive, robot, settings)
    space = problem.space
    kind = CrispnessObjective if settings.objective == "crispness" else MapObjective
    objective = kind(problem)
    truth = space.from_dict(drive.truth, "truth")
    best = float(objective(truth)[0])
    for laser in space.lasers:
        index = space.names.index(f"{laser}.x")
        for by in (-0.015, 0.015):
            value = float(objective(moved(truth, index, by))[0])
            assert value < best * (1 - drop), (f"{laser}.x {by:+.3f} m", value, best)
