"""True robot motion: drive planning, fine-step kinematics and the odometry model (docs/method.md).

The planner strings together three kinds of motion primitive, each started
and ended at rest with linear speed ramps:

- ``straight``: a line of given length;
- ``arc``: constant curvature, given length and heading change;
- ``spin``: turn on the spot by a given angle.

Every region must see all three (any one alone leaves odometry parameters
unobservable), the robot must cross floor boundaries, and the robot disc plus
a margin must never touch a wall or obstacle. The plan is rendered into body
velocities (v, w) per fine step and integrated with the midpoint rule of
the paper's eq. 5 (docs/method.md), so the wheel rotations derived per step from
the floor's (Rl, Rr, l) reproduce the path exactly through
:func:`floorcal.robot.kinematics.integrate_reference`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar, Literal

import numpy as np

from floorcal.sim.world import World

Kind = Literal["straight", "arc", "spin"]
KINDS: tuple[Kind, ...] = ("straight", "arc", "spin")
KIND_CODE = {"rest": 0, "straight": 1, "arc": 2, "spin": 3}


class PlanningError(ValueError):
    """The world leaves no room to drive the robot (raised as SimError by simulate)."""


# ---------------------------------------------------------------- odometry


# ---------------------------------------------------------------- planning


@dataclass(frozen=True)
class TrajectoryConfig:
    """How the simulated operator drives; lengths m, speeds m/s, rates rad/s, times s."""

    robot_radius: float = 0.25  # Pioneer 2DX-sized disc around the axle centre
    clearance_margin: float = 0.10  # kept free beyond the robot radius
    track_width: float = 0.36  # nominal B for keeping wheel speeds in limits
    min_speed: float = 0.05
    max_speed: float = 0.085  # body speed; the paper drove below 0.1 m/s
    max_wheel_speed: float = 0.095  # ground speed of either wheel
    min_turn_rate: float = 0.25  # spins
    max_turn_rate: float = 0.45
    ramp_time: float = 0.6  # linear acceleration / deceleration time of each primitive
    start_pause: float = 2.0  # at rest before the first motion
    min_pause: float = 0.3  # at rest between primitives
    max_pause: float = 1.2
    min_straight: float = 0.25
    max_straight: float = 1.3
    min_arc_radius: float = 0.35
    max_arc_radius: float = 2.0
    min_arc_angle: float = 0.5  # rad of heading change
    max_arc_angle: float = 2.6
    max_arc_length: float = 1.8
    min_spin_angle: float = 0.5
    max_spin_angle: float = 2.6
    candidates_per_kind: int = 12  # random candidates drawn per kind at each step

    @property
    def clearance(self) -> float:
        """Distance the robot origin keeps from walls and obstacles, m."""
        return self.robot_radius + self.clearance_margin


@dataclass(frozen=True)
class Primitive:
    """One motion from rest to rest, then a pause."""

    kind: Kind
    length: float  # m travelled by the robot origin (0 for a spin)
    turn: float  # rad, signed heading change (0 for a straight)
    cruise: float  # m/s (straight, arc) or rad/s (spin), top of the trapezoid
    ramp: float  # s of acceleration and of deceleration
    pause: float  # s at rest afterwards

    @property
    def magnitude(self) -> float:
        return abs(self.turn) if self.kind == "spin" else self.length

    @property
    def motion_time(self) -> float:
        return self.magnitude / self.cruise + self.ramp

    @property
    def duration(self) -> float:
        return self.motion_time + self.pause


@dataclass(frozen=True)
class Plan:
    start: tuple[float, float, float]  # x, y (m), yaw (rad)
    start_pause: float
    primitives: tuple[Primitive, ...]


def _wrap(angle: float) -> float:
    return float((angle + np.pi) % (2.0 * np.pi) - np.pi)


def primitive_points(
    pose: tuple[float, float, float], primitive: Primitive, spacing: float = 0.01
) -> tuple[np.ndarray, tuple[float, float, float]]:
    """Exact origin positions every ``spacing`` m along a primitive, and its end pose."""
    x0, y0, th0 = pose
    if primitive.kind == "spin":
        return np.array([[x0, y0]]), (x0, y0, th0 + primitive.turn)
    count = max(2, int(np.ceil(primitive.length / spacing)) + 1)
    s = np.linspace(0.0, primitive.length, count)
    if primitive.kind == "straight":
        xs, ys, th_end = x0 + s * np.cos(th0), y0 + s * np.sin(th0), th0
    else:
        curvature = primitive.turn / primitive.length
        th = th0 + curvature * s
        xs = x0 + (np.sin(th) - np.sin(th0)) / curvature
        ys = y0 - (np.cos(th) - np.cos(th0)) / curvature
        th_end = th0 + primitive.turn
    return np.stack([xs, ys], axis=1), (float(xs[-1]), float(ys[-1]), float(th_end))


@dataclass(frozen=True)
class _Pacing:
    """How the planner picks its targets and how long it pursues one."""

    other_floor: bool  # a new target is always on a floor other than the robot's
    reach_weight: float  # a target is the candidate of most new ground - this x its distance
    metres_per_step: float | None  # steps per target: 6, or 1 per this many m of its distance
    min_seconds: float  # a floor with less than this of a kind urgently needs it


# Two pacings, chosen by the world's size. ROOM_PACING, for a world whose bounding
# box has a diagonal up to LONG_WORLD (every built-in world but the corridor, whose
# drives it leaves as they always were): each target is on another floor, new ground
# close by, given up after six primitives. In a long world that keeps the robot in
# the middle: targets fall just across a boundary, the robot turns back as soon as it
# is over it, and a far target is given up halfway. LONG_PACING: a target may be on
# the robot's own floor (if that is the least driven), new ground counts more than
# closeness, the robot gets one primitive per 0.5 m of the target's distance, and a
# floor needs 20 s (not 6) of each kind, so the drive runs the world's length with
# all three kinds on every floor.
LONG_WORLD = 9.0  # m
ROOM_PACING = _Pacing(other_floor=True, reach_weight=0.8, metres_per_step=None, min_seconds=6.0)
LONG_PACING = _Pacing(other_floor=False, reach_weight=0.2, metres_per_step=0.5, min_seconds=20.0)


class _Planner:
    """Greedy sampling planner: at each step score random feasible primitives."""

    # Shares of moving time per region the planner aims for, per kind.
    TARGET_SHARE: ClassVar[dict[str, float]] = {"straight": 0.35, "arc": 0.35, "spin": 0.2}
    STEPS_PER_TARGET: ClassVar[int] = 6  # primitives to reach a target before another is picked

    def __init__(self, world: World, config: TrajectoryConfig, rng: np.random.Generator) -> None:
        self.world = world
        self.config = config
        self.rng = rng
        self.usage = np.zeros((len(world.labels), len(KINDS)))  # s per label and kind
        xmin, ymin, xmax, ymax = world.bounds
        long_world = float(np.hypot(xmax - xmin, ymax - ymin)) > LONG_WORLD
        self.pacing = LONG_PACING if long_world else ROOM_PACING

    def steps_for(self, pose: tuple[float, float, float], target: np.ndarray) -> int:
        """How many primitives the robot may spend on reaching ``target`` from ``pose``."""
        per_step = self.pacing.metres_per_step
        if per_step is None:
            return self.STEPS_PER_TARGET
        distance = float(np.hypot(target[0] - pose[0], target[1] - pose[1]))
        return max(self.STEPS_PER_TARGET, math.ceil(distance / per_step))

    def free_points(self, label: int | None, extra: float, count: int) -> np.ndarray:
        """Up to ``count`` random points with clearance (on floor ``label`` if given)."""
        xmin, ymin, xmax, ymax = self.world.bounds
        for margin in (extra, extra / 2, 0.0):
            points = self.rng.uniform((xmin, ymin), (xmax, ymax), size=(4000, 2))
            ok = self.world.clearance(points) >= self.config.clearance + margin
            if label is not None:
                ok &= self.world.label_index_at(points) == label
            if ok.any():
                return points[ok][:count]
        where = "anywhere" if label is None else f"on floor '{self.world.labels[label]}'"
        raise PlanningError(
            f"world '{self.world.name}' has no free space {where} for a robot needing "
            f"{self.config.clearance:.2f} m clearance"
        )

    def next_target(self, current_label: int, visited: np.ndarray) -> np.ndarray:
        """A point on the least-driven (other) floor, far from where the robot has been."""
        dwell = self.usage.sum(axis=1)
        if len(dwell) > 1 and self.pacing.other_floor:
            dwell[current_label] = np.inf  # always head for another floor
        label = int(np.argmin(dwell))
        options = self.free_points(label, extra=0.1, count=32)
        gaps = np.hypot(
            options[:, None, 0] - visited[None, :, 0], options[:, None, 1] - visited[None, :, 1]
        ).min(axis=1)
        here = visited[-1]
        reach = np.hypot(options[:, 0] - here[0], options[:, 1] - here[1])
        score = gaps - self.pacing.reach_weight * reach
        return options[int(np.argmax(score))]  # new ground, not too far

    def candidates(
        self, pose: tuple[float, float, float], target: np.ndarray, last: Kind | None
    ) -> list[Primitive]:
        cfg, rng = self.config, self.rng
        x, y, th = pose
        distance = float(np.hypot(target[0] - x, target[1] - y))
        bearing = _wrap(float(np.arctan2(target[1] - y, target[0] - x)) - th)
        out: list[Primitive] = []

        def pause() -> float:
            return float(rng.uniform(cfg.min_pause, cfg.max_pause))

        def straight(length: float) -> Primitive:
            speed = rng.uniform(cfg.min_speed, min(cfg.max_speed, cfg.max_wheel_speed))
            return Primitive("straight", length, 0.0, speed, cfg.ramp_time, pause())

        def arc(radius: float, turn: float) -> Primitive:
            length = radius * abs(turn)
            speed_cap = cfg.max_wheel_speed / (1.0 + cfg.track_width / (2.0 * radius))
            speed = rng.uniform(cfg.min_speed, max(cfg.min_speed, min(cfg.max_speed, speed_cap)))
            speed = min(speed, speed_cap)
            return Primitive("arc", length, turn, speed, cfg.ramp_time, pause())

        def spin(turn: float) -> Primitive:
            rate_cap = cfg.max_wheel_speed / (cfg.track_width / 2.0)
            rate = min(rng.uniform(cfg.min_turn_rate, cfg.max_turn_rate), rate_cap)
            return Primitive("spin", 0.0, turn, rate, cfg.ramp_time, pause())

        # Towards the target.
        if abs(bearing) > 0.3 and last != "spin":
            out.append(spin(bearing + rng.normal(0.0, 0.15)))
        if abs(bearing) < 0.35 and distance > cfg.min_straight:
            length = min(cfg.max_straight, distance - rng.uniform(0.0, 0.3))
            out.append(straight(max(cfg.min_straight, length)))
        if 0.05 < abs(bearing) < 1.4:
            radius = distance / (2.0 * abs(np.sin(bearing)))  # circle through the target
            if cfg.min_arc_radius <= radius <= cfg.max_arc_radius:
                turn = 2.0 * bearing * rng.uniform(0.6, 1.0)
                if radius * abs(turn) <= cfg.max_arc_length:
                    out.append(arc(radius, turn))
        # Random exploration.
        for _ in range(cfg.candidates_per_kind):
            out.append(straight(rng.uniform(cfg.min_straight, cfg.max_straight)))
            radius = rng.uniform(cfg.min_arc_radius, cfg.max_arc_radius)
            max_angle = min(cfg.max_arc_angle, cfg.max_arc_length / radius)
            if max_angle >= cfg.min_arc_angle:
                angle = rng.uniform(cfg.min_arc_angle, max_angle)
                out.append(arc(radius, angle * rng.choice((-1.0, 1.0))))
            if last != "spin":
                angle = rng.uniform(cfg.min_spin_angle, cfg.max_spin_angle)
                out.append(spin(angle * rng.choice((-1.0, 1.0))))
        return out

    def cost_to(self, pose: tuple[float, float, float], target: np.ndarray) -> float:
        x, y, th = pose
        bearing = _wrap(float(np.arctan2(target[1] - y, target[0] - x)) - th)
        return float(np.hypot(target[0] - x, target[1] - y)) + 0.3 * abs(bearing)

    def need(self, label: int, kind: Kind) -> float:
        """Bonus for doing ``kind`` on ``label``: larger the rarer it has been there."""
        k = KINDS.index(kind)
        done = self.usage[label, k]
        share = done / max(self.usage[label].sum(), 1e-9)
        target = self.TARGET_SHARE[kind]
        bonus = 0.8 * max(0.0, target - share) / target
        if done < self.pacing.min_seconds:
            bonus += 1.0
        return bonus

    def plan(self, duration: float) -> Plan:
        cfg = self.config
        start_xy = self.free_points(None, extra=0.3, count=1)[0]
        pose = (float(start_xy[0]), float(start_xy[1]), float(self.rng.uniform(-np.pi, np.pi)))
        start = pose
        elapsed = cfg.start_pause
        primitives: list[Primitive] = []
        label = int(self.world.label_index_at(np.array(pose[:2]))[()])
        visited = [np.array([pose[:2]])]
        target = self.next_target(label, visited[0])
        steps_on_target, target_steps = 0, self.steps_for(pose, target)
        last: Kind | None = None
        while elapsed < duration:
            best: tuple[float, Primitive, np.ndarray, tuple[float, float, float]] | None = None
            before = self.cost_to(pose, target)
            for candidate in self.candidates(pose, target, last):
                points, end = primitive_points(pose, candidate)
                # 1 cm sampling: with 5 mm to spare the path between samples stays clear.
                if (
                    candidate.kind != "spin"
                    and self.world.clearance(points).min() < cfg.clearance + 0.005
                ):
                    continue
                labels = self.world.label_index_at(points)
                labels = labels[labels >= 0]  # off every region only in an untiled World
                if len(labels) == 0:
                    continue
                fractions = np.bincount(labels, minlength=len(self.world.labels)) / len(labels)
                bonus = sum(
                    f * self.need(i, candidate.kind) for i, f in enumerate(fractions) if f > 0
                )
                score = before - self.cost_to(end, target) + bonus + self.rng.uniform(0.0, 0.4)
                if best is None or score > best[0]:
                    best = (score, candidate, labels, end)
            if best is None:  # boxed in (cannot happen after a spin): turn around
                turn = float(self.rng.uniform(cfg.min_spin_angle, cfg.max_spin_angle))
                chosen = Primitive("spin", 0.0, turn, cfg.min_turn_rate, cfg.ramp_time, 0.5)
                labels = self.world.label_index_at(np.array([pose[:2]]))
                end = (pose[0], pose[1], pose[2] + turn)
            else:
                _, chosen, labels, end = best
            moving = chosen.motion_time
            np.add.at(self.usage[:, KINDS.index(chosen.kind)], labels, moving / len(labels))
            primitives.append(chosen)
            elapsed += chosen.duration
            pose, last = end, chosen.kind
            visited.append(np.array([pose[:2]]))
            steps_on_target += 1
            label = int(labels[-1])
            reached = np.hypot(target[0] - pose[0], target[1] - pose[1]) < 0.5
            if reached or steps_on_target > target_steps:
                target = self.next_target(label, np.concatenate(visited))
                steps_on_target, target_steps = 0, self.steps_for(pose, target)
        return Plan(start=start, start_pause=cfg.start_pause, primitives=tuple(primitives))


def plan_trajectory(
    world: World, config: TrajectoryConfig, duration: float, rng: np.random.Generator
) -> Plan:
    """A collision-free drive of at least ``duration`` s; deterministic for the rng state."""
    return _Planner(world, config, rng).plan(duration)


# ---------------------------------------------------------------- rendering


@dataclass(eq=False)
class TruePath:
    """Ground-truth motion on the fine time grid t_k = k dt (s from session start)."""

    dt: float
    x: np.ndarray  # (n+1,) m
    y: np.ndarray  # (n+1,) m
    yaw: np.ndarray  # (n+1,) rad, continuous (not wrapped)
    v: np.ndarray  # (n,) m/s during step k
    w: np.ndarray  # (n,) rad/s during step k
    kind: np.ndarray  # (n,) int8, KIND_CODE of the motion during step k
    label_index: np.ndarray  # (n,) floor label index under the origin at the step start

    @property
    def times(self) -> np.ndarray:
        return self.dt * np.arange(len(self.x))

    def pose_at(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Pose at arbitrary times (s), linear between fine steps (sub-micrometre error)."""
        grid = self.times
        return (
            np.interp(times, grid, self.x),
            np.interp(times, grid, self.y),
            np.interp(times, grid, self.yaw),
        )


def render_path(plan: Plan, world: World, duration: float, dt: float) -> TruePath:
    """Body velocities per fine step from the plan, integrated into the true path."""
    steps = round(duration / dt)
    v = np.zeros(steps)
    w = np.zeros(steps)
    kind = np.zeros(steps, dtype=np.int8)
    cursor = round(plan.start_pause / dt)
    for primitive in plan.primitives:
        if cursor >= steps:
            break
        count = max(1, round(primitive.motion_time / dt))
        t = (np.arange(count) + 0.5) * dt
        ramp = min(primitive.ramp, count * dt / 2.0)
        shape = np.minimum(1.0, np.minimum(t, count * dt - t) / ramp)
        # Scale so the rendered motion covers the primitive's magnitude exactly.
        speed = shape * (primitive.magnitude / (shape.sum() * dt))
        end = min(cursor + count, steps)
        used = slice(0, end - cursor)
        if primitive.kind == "spin":
            w[cursor:end] = np.sign(primitive.turn) * speed[used]
        else:
            v[cursor:end] = speed[used]
            w[cursor:end] = speed[used] * (primitive.turn / primitive.length)
        kind[cursor:end] = KIND_CODE[primitive.kind]
        cursor += count + round(primitive.pause / dt)

    x0, y0, th0 = plan.start
    yaw = th0 + np.concatenate([[0.0], np.cumsum(w * dt)])
    heading = yaw[:-1] + w * dt / 2.0  # eq. 5 midpoint rule
    x = x0 + np.concatenate([[0.0], np.cumsum(v * dt * np.cos(heading))])
    y = y0 + np.concatenate([[0.0], np.cumsum(v * dt * np.sin(heading))])
    label_index = world.label_index_at(np.stack([x[:-1], y[:-1]], axis=1))
    return TruePath(dt=dt, x=x, y=y, yaw=yaw, v=v, w=w, kind=kind, label_index=label_index)
