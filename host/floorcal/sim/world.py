"""The simulated world as data: a closed room, obstacles and floor regions.

A world is read from YAML (see ``worlds/paper_room.yaml`` and docs/simulator.md)::

    name: paper_room
    room: [[0, 0], [4, 0], [4, 5], [0, 5]]        # wall polygon, m
    obstacles:
      - {name: cabinet, polygon: [[0, 1.2], [0.45, 1.2], [0.45, 2.0], [0, 2.0]]}
      - {name: pillar, centre: [1.1, 3.8], radius: 0.1}
    regions:                                       # must tile the room
      - {label: carpet1, material: carpet1, polygon: [...]}
      - {label: blue_rubber, material: blue_rubber, polygon: [...]}

Coordinates are metres in the world frame. Everything solid (walls, obstacle
edges, pillars) is what the lasers see and what the robot must keep clear of.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from floorcal.errors import FloorcalError
from floorcal.sim.colour import MATERIAL_NAMES
from floorcal.sim.planar import distance_to_segments
from floorcal.yaml_file import first_unknown, nearest, read_yaml, unknown

WORLDS_DIR = Path(__file__).resolve().parent / "worlds"
DEFAULT_WORLD = "paper_room"

# Grid step (m) of the check that regions tile the room; offset so that grid
# points never sit exactly on the round-numbered region edges of a world file.
_TILING_STEP = 0.02
_TILING_OFFSET = 0.00731


class WorldError(FloorcalError):
    """A world file that cannot be used; the message names the file and the fault."""


@dataclass(frozen=True)
class Circle:
    """A round obstacle (pillar, bin): centre (m) and radius (m)."""

    x: float
    y: float
    radius: float


@dataclass(frozen=True, eq=False)
class FloorRegion:
    """One floor area: a polygon, the label the floor classes use, its material."""

    label: str
    material: str
    polygon: np.ndarray  # (V, 2) float64, counter-clockwise, m


@dataclass(frozen=True, eq=False)
class World:
    """A closed room with obstacles, tiled by floor regions."""

    name: str
    room: np.ndarray  # (V, 2) float64 wall polygon, counter-clockwise, m
    obstacle_polygons: tuple[np.ndarray, ...] = ()
    obstacle_circles: tuple[Circle, ...] = ()
    regions: tuple[FloorRegion, ...] = ()
    source: str = "<memory>"
    obstacle_names: tuple[str, ...] = field(default=())

    @cached_property
    def labels(self) -> tuple[str, ...]:
        """Floor labels in order of first appearance; class_id = index here."""
        return tuple(dict.fromkeys(region.label for region in self.regions))

    @cached_property
    def materials(self) -> dict[str, str]:
        """Material of each floor label."""
        return {region.label: region.material for region in self.regions}

    @cached_property
    def segments(self) -> np.ndarray:
        """(M, 4) wall and obstacle-polygon edges as (x0, y0, x1, y1), m."""
        parts = [_polygon_edges(self.room)]
        parts += [_polygon_edges(polygon) for polygon in self.obstacle_polygons]
        return np.concatenate(parts, axis=0)

    @cached_property
    def circles(self) -> np.ndarray:
        """(C, 3) round obstacles as (x, y, radius), m."""
        if not self.obstacle_circles:
            return np.zeros((0, 3))
        return np.array([[c.x, c.y, c.radius] for c in self.obstacle_circles])

    @cached_property
    def bounds(self) -> tuple[float, float, float, float]:
        """Room bounding box (xmin, ymin, xmax, ymax), m."""
        lo = self.room.min(axis=0)
        hi = self.room.max(axis=0)
        return float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])

    def region_index_at(self, points: np.ndarray) -> np.ndarray:
        """Index into ``regions`` of the region holding each point, -1 if none.

        ``points`` has shape (..., 2); the result has shape (...).
        """
        pts = np.asarray(points, dtype=float)
        flat = pts.reshape(-1, 2)
        index = np.full(len(flat), -1, dtype=np.int64)
        for i, region in enumerate(self.regions):
            unassigned = index < 0
            if not unassigned.any():
                break
            inside = points_in_polygon(flat[unassigned], region.polygon)
            index[np.flatnonzero(unassigned)[inside]] = i
        return index.reshape(pts.shape[:-1])

    def label_index_at(self, points: np.ndarray) -> np.ndarray:
        """Index into ``labels`` of the floor under each point, -1 outside every region."""
        region_index = self.region_index_at(points)
        region_to_label = np.array(
            [self.labels.index(region.label) for region in self.regions] + [-1], dtype=np.int64
        )
        return region_to_label[region_index]  # index -1 picks the trailing -1

    def floor_at(self, points: np.ndarray) -> np.ndarray:
        """Floor label under each point (numpy unicode array), "" outside every region."""
        names = np.array([*self.labels, ""])
        return names[self.label_index_at(points)]

    def clearance(self, points: np.ndarray) -> np.ndarray:
        """Signed distance (m) from each point to the nearest wall or obstacle.

        Negative for points outside the room or inside an obstacle.
        """
        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        distance = distance_to_segments(pts, self.segments)
        solid = ~points_in_polygon(pts, self.room)
        for polygon in self.obstacle_polygons:
            solid |= points_in_polygon(pts, polygon)
        for circle in self.obstacle_circles:
            to_circle = np.hypot(pts[:, 0] - circle.x, pts[:, 1] - circle.y) - circle.radius
            solid |= to_circle < 0
            distance = np.minimum(distance, np.abs(to_circle))
        return np.where(solid, -distance, distance).reshape(np.shape(points)[:-1])


# ---------------------------------------------------------------- geometry


def _polygon_edges(polygon: np.ndarray) -> np.ndarray:
    return np.concatenate([polygon, np.roll(polygon, -1, axis=0)], axis=1)


def polygon_area(polygon: np.ndarray) -> float:
    """Signed area (m^2), positive for counter-clockwise vertex order."""
    x, y = polygon[:, 0], polygon[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def points_in_polygon(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """Crossing-number test, vectorised over points; (N, 2) -> (N,) bool.

    The half-open rule makes a point on an edge shared by two polygons of a
    tiling belong to exactly one of them.
    """
    x, y = points[:, 0], points[:, 1]
    inside = np.zeros(len(points), dtype=bool)
    xj, yj = polygon[-1]
    with np.errstate(divide="ignore", invalid="ignore"):
        for xi, yi in polygon:
            straddles = (yi > y) != (yj > y)
            x_cross = (xj - xi) * (y - yi) / (yj - yi) + xi
            inside ^= straddles & (x < x_cross)
            xj, yj = xi, yi
    return inside


def _segments_cross(p1: np.ndarray, p2: np.ndarray, q1: np.ndarray, q2: np.ndarray) -> bool:
    """Proper or touching intersection of segments p1p2 and q1q2."""

    def orient(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> float:
        return float((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))

    d1, d2 = orient(q1, q2, p1), orient(q1, q2, p2)
    d3, d4 = orient(p1, p2, q1), orient(p1, p2, q2)
    return (d1 * d2 <= 0) and (d3 * d4 <= 0)


def _self_intersects(polygon: np.ndarray) -> bool:
    count = len(polygon)
    for i in range(count):
        for j in range(i + 1, count):
            if j == i + 1 or (i == 0 and j == count - 1):
                continue  # neighbours share a vertex by construction
            if _segments_cross(
                polygon[i], polygon[(i + 1) % count], polygon[j], polygon[(j + 1) % count]
            ):
                return True
    return False


# ---------------------------------------------------------------- loading


def load_world(path: str | Path) -> World:
    """Read a world YAML file; raises :class:`WorldError` naming the file and the fault.

    A path that does not exist is often a mistyped built-in world name
    (``--world paper_rom``): the message then lists the built-in worlds.
    """
    if not Path(path).exists():
        name = Path(path).name
        hint = builtin_world_hint(name)
        if str(path) == name and not Path(name).suffix:  # a bare name, not a file path
            raise WorldError(f"{path}: no such built-in world or world file {hint}")
        raise WorldError(f"{path}: cannot read world file: no such file {hint}")
    data = read_yaml(path, WorldError, "world file")
    return world_from_dict(data, source=str(path))


def builtin_world_hint(name: str) -> str:
    """``(did you mean 'paper_room'? built-in worlds: l_office, paper_room, six_floors)``."""
    names = builtin_world_names()
    guess = nearest(Path(name).stem, names)
    listing = f"built-in worlds: {', '.join(names)}"
    return f"(did you mean '{guess}'? {listing})" if guess else f"({listing})"


def builtin_world_path(name: str = DEFAULT_WORLD) -> Path:
    """Path of a world shipped in ``floorcal/sim/worlds``; WorldError if unknown."""
    path = WORLDS_DIR / f"{name}.yaml"
    if not path.is_file():
        raise WorldError(f"{name}: no such built-in world {builtin_world_hint(name)}")
    return path


def builtin_world_names() -> list[str]:
    """Names of the worlds shipped with the simulator."""
    return sorted(p.stem for p in WORLDS_DIR.glob("*.yaml"))


def default_world() -> World:
    """The paper-like 4 m x 5 m room with carpet1 and blue_rubber."""
    return load_world(builtin_world_path(DEFAULT_WORLD))


def single_floor_world(world: World, material: str, label: str | None = None) -> World:
    """The same room and obstacles with one floor region of ``material`` covering it.

    For drives entirely on one floor (e.g. to collect classifier training data).
    """
    if material not in MATERIAL_NAMES:
        raise WorldError(f"{world.source}: {unknown(material, MATERIAL_NAMES, 'material')}")
    region = FloorRegion(label=label or material, material=material, polygon=world.room.copy())
    return World(
        name=f"{world.name}-{material}",
        room=world.room,
        obstacle_polygons=world.obstacle_polygons,
        obstacle_circles=world.obstacle_circles,
        regions=(region,),
        source=world.source,
        obstacle_names=world.obstacle_names,
    )


class _Reader:
    """Typed access to the parsed YAML with file-naming one-line errors."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, message: str) -> WorldError:
        return WorldError(f"{self.source}: {message}")

    def mapping(self, value: Any, where: str, allowed: set[str]) -> dict[str, Any]:
        if not isinstance(value, dict):
            raise self.fail(f"{where} must be a mapping, got {type(value).__name__}")
        message = first_unknown(value, allowed)
        if message:
            raise self.fail(f"{where}: {message}")
        return value

    def require(self, mapping: dict[str, Any], key: str, where: str) -> Any:
        if key not in mapping:
            raise self.fail(f"{where}: missing key '{key}'" if where else f"missing key '{key}'")
        return mapping[key]

    def number(self, value: Any, where: str) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
            raise self.fail(f"{where} must be a finite number, got {value!r}")
        return float(value)

    def name(self, value: Any, where: str) -> str:
        if not isinstance(value, str) or not value.strip():
            raise self.fail(f"{where} must be a non-empty string, got {value!r}")
        return value

    def point(self, value: Any, where: str) -> np.ndarray:
        if not isinstance(value, (list, tuple)) or len(value) != 2:
            raise self.fail(f"{where} must be a point [x, y], got {value!r}")
        return np.array([self.number(v, where) for v in value])

    def polygon(self, value: Any, where: str) -> np.ndarray:
        if not isinstance(value, (list, tuple)) or len(value) < 3:
            raise self.fail(f"{where}: bad polygon: needs at least 3 [x, y] points")
        polygon = np.array([self.point(p, f"{where}[{i}]") for i, p in enumerate(value)])
        if np.allclose(polygon[0], polygon[-1]) and len(polygon) > 3:
            polygon = polygon[:-1]  # a closing repeat of the first vertex is tolerated
        if _self_intersects(polygon):
            raise self.fail(f"{where}: bad polygon: edges cross each other")
        area = polygon_area(polygon)
        if abs(area) < 1e-9:
            raise self.fail(f"{where}: bad polygon: zero area")
        return polygon if area > 0 else polygon[::-1].copy()


def world_from_dict(data: Any, source: str = "<dict>") -> World:
    """Build and check a :class:`World` from parsed YAML (see the module docstring)."""
    read = _Reader(source)
    top = read.mapping(data, "world", {"name", "description", "room", "obstacles", "regions"})
    name = read.name(top.get("name", Path(source).stem), "name")
    room = read.polygon(read.require(top, "room", ""), "room")

    polygons: list[np.ndarray] = []
    circles: list[Circle] = []
    names: list[str] = []
    obstacles = top.get("obstacles") or []
    if not isinstance(obstacles, list):
        raise read.fail("obstacles must be a list")
    for i, raw in enumerate(obstacles):
        where = f"obstacles[{i}]"
        entry = read.mapping(raw, where, {"name", "polygon", "centre", "radius"})
        names.append(str(entry.get("name", f"obstacle{i}")))
        if "polygon" in entry:
            if "centre" in entry or "radius" in entry:
                raise read.fail(f"{where}: give either polygon or centre + radius, not both")
            polygon = read.polygon(entry["polygon"], f"{where}.polygon")
            outside = ~_inside_or_on(polygon, room)
            if outside.any():
                vx, vy = polygon[np.argmax(outside)]
                raise read.fail(f"{where}: obstacle outside the room at ({vx:g}, {vy:g})")
            polygons.append(polygon)
        else:
            centre = read.point(read.require(entry, "centre", where), f"{where}.centre")
            radius = read.number(read.require(entry, "radius", where), f"{where}.radius")
            if radius <= 0:
                raise read.fail(f"{where}.radius must be > 0, got {radius:g}")
            circle = Circle(float(centre[0]), float(centre[1]), radius)
            if not points_in_polygon(centre[None, :], room)[0] or (
                distance_to_segments(centre[None, :], _polygon_edges(room))[0] < radius - 1e-9
            ):
                raise read.fail(f"{where}: circle sticks out of the room")
            circles.append(circle)

    regions_raw = read.require(top, "regions", "")
    if not isinstance(regions_raw, list) or not regions_raw:
        raise read.fail("regions must be a non-empty list")
    regions: list[FloorRegion] = []
    for i, raw in enumerate(regions_raw):
        entry = read.mapping(raw, f"regions[{i}]", {"label", "material", "polygon"})
        label = read.name(read.require(entry, "label", f"regions[{i}]"), f"regions[{i}].label")
        where = f"regions[{i}] ('{label}')"
        material = read.name(read.require(entry, "material", where), f"{where}.material")
        if material not in MATERIAL_NAMES:
            raise read.fail(f"{where}: {unknown(material, MATERIAL_NAMES, 'material')}")
        polygon = read.polygon(read.require(entry, "polygon", where), f"{where}.polygon")
        outside = ~_inside_or_on(polygon, room)
        if outside.any():
            vx, vy = polygon[np.argmax(outside)]
            raise read.fail(f"{where}: region outside the room at ({vx:g}, {vy:g})")
        for other in regions:
            if other.label == label and other.material != material:
                raise read.fail(f"{where}: label '{label}' already has material '{other.material}'")
        regions.append(FloorRegion(label=label, material=material, polygon=polygon))

    world = World(
        name=name,
        room=room,
        obstacle_polygons=tuple(polygons),
        obstacle_circles=tuple(circles),
        regions=tuple(regions),
        source=source,
        obstacle_names=tuple(names),
    )
    _check_tiling(world, read)
    return world


def _inside_or_on(polygon: np.ndarray, room: np.ndarray, tolerance: float = 1e-9) -> np.ndarray:
    inside = points_in_polygon(polygon, room)
    on_edge = distance_to_segments(polygon, _polygon_edges(room)) <= tolerance
    return inside | on_edge


def _check_tiling(world: World, read: _Reader) -> None:
    """Regions must cover the room without overlapping (checked on a fine grid)."""
    xmin, ymin, xmax, ymax = world.bounds
    gx = np.arange(xmin + _TILING_OFFSET, xmax, _TILING_STEP)
    gy = np.arange(ymin + _TILING_OFFSET * 1.37, ymax, _TILING_STEP)
    grid = np.stack(np.meshgrid(gx, gy), axis=-1).reshape(-1, 2)
    grid = grid[points_in_polygon(grid, world.room)]
    hits = np.zeros(len(grid), dtype=np.int64)
    first = np.full(len(grid), -1)
    for i, region in enumerate(world.regions):
        inside = points_in_polygon(grid, region.polygon)
        doubled = inside & (hits > 0)
        if doubled.any():
            k = int(np.argmax(doubled))
            other = world.regions[first[k]].label
            raise read.fail(
                f"floor regions '{other}' and '{region.label}' overlap near "
                f"({grid[k, 0]:.2f}, {grid[k, 1]:.2f})"
            )
        first[inside] = i
        hits += inside
    uncovered = hits == 0
    if uncovered.any():
        k = int(np.argmax(uncovered))
        raise read.fail(
            f"floor regions do not cover the room near ({grid[k, 0]:.2f}, {grid[k, 1]:.2f})"
        )
