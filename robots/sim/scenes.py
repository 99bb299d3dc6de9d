"""Scenes as data files (``robots/scenes/*.json``), validated and randomised by seed.

A scene gives the arena, the start pose of the head, a target (with scripted shifts), fixed
and movable obstacles, walls, and optional generators (a peg grid, random cylinders). A seed
jitters obstacle positions and the start pose; the same seed gives the same scene.

>>> s = load_scene("peg-array", seed=0)
>>> s.name, len(s.obstacles), s.target.radius
('peg-array', 20, 0.2)
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np

from robots.errors import SceneError

__all__ = ["Obstacle", "Wall", "Target", "Scene", "SCENE_DIR", "scene_names", "load_scene", "parse_scene", "MAX_OBSTACLES",
           "MAX_WALLS", "MAX_SHIFTS"]

SCENE_DIR = Path(__file__).resolve().parents[1] / "scenes"


@dataclass(frozen=True)
class Obstacle:
    """A cylinder (``size`` = radius) or a box (``size`` = half-extents x, y), in metres."""

    name: str
    shape: Literal["cylinder", "box"]
    position: tuple[float, float]
    size: tuple[float, ...]
    height: float = 0.3
    yaw: float = 0.0
    movable: bool = False
    mass: float = 1.0

    @property
    def radius(self) -> float:
        """The radius of the circle that contains the footprint."""
        return self.size[0] if self.shape == "cylinder" else math.hypot(*self.size[:2])


@dataclass(frozen=True)
class Wall:
    name: str
    start: tuple[float, float]
    end: tuple[float, float]
    thickness: float = 0.05
    height: float = 0.3


@dataclass(frozen=True)
class Target:
    position: tuple[float, float]
    radius: float = 0.2
    shifts: tuple[tuple[float, tuple[float, float]], ...] = ()  # (time s, new position)

    def position_at(self, t: float) -> tuple[float, float]:
        pos = self.position
        for when, where in self.shifts:
            if t >= when:
                pos = where
        return pos


@dataclass(frozen=True)
class Scene:
    name: str
    arena: tuple[float, float]
    start: tuple[float, float, float]  # head x, y (m), heading (rad)
    target: Target
    obstacles: tuple[Obstacle, ...] = ()
    walls: tuple[Wall, ...] = ()
    duration: float = 30.0  # s, a sensible episode length
    description: str = ""
    seed: int | None = None
    source: str = field(default="", compare=False)


def scene_names() -> list[str]:
    """The scenes shipped in ``robots/scenes``."""
    return sorted(p.stem for p in SCENE_DIR.glob("*.json"))


def load_scene(name_or_path: str | Path, seed: int | None = None) -> Scene:
    """Load a shipped scene by name or a scene file by path, randomised by ``seed``."""
    path = Path(name_or_path)
    if path.suffix != ".json":
        candidate = SCENE_DIR / f"{name_or_path}.json"
        if not candidate.exists():
            raise SceneError(f"unknown scene {str(name_or_path)!r}; shipped scenes: {', '.join(scene_names())}")
        path = candidate
    if not path.exists():
        raise SceneError(f"scene file {path} does not exist")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as err:
        raise SceneError(f"scene file {path}: not valid JSON: {err.msg} at line {err.lineno}, column {err.colno}") from None
    return parse_scene(data, seed=seed, source=str(path))


# ------------------------------------------------------------------------------ validation
#: limits on what a scene may ask for (refused beyond them, with the key named)
MAX_OBSTACLES = 10_000  # obstacles in all: listed, pegs and random ones
MAX_WALLS = 1_000
MAX_SHIFTS = 1_000  # target shifts
MAX_ARENA = 1_000.0  # m, each side
MAX_DURATION = 24 * 3600.0  # s


class _Reader:
    """Reads one object of a scene; errors name the key by its path (``target.position``)."""

    def __init__(self, source: str, path: str = ""):
        self.source, self.path = source, path

    def key(self, key: str) -> str:
        return f"{self.path}.{key}" if self.path else key

    def child(self, key: str) -> _Reader:
        return _Reader(self.source, self.key(key))

    def fail(self, key: str, msg: str) -> SceneError:
        return SceneError(f"scene {self.source}: {self.key(key)} {msg}")

    def number(self, d: Mapping[str, Any], key: str, default: float | None = None, positive: bool = False,
               low: float | None = None, high: float | None = None) -> float:
        if key not in d:
            if default is None:
                raise self.fail(key, "is missing")
            return default
        v = d[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise self.fail(key, f"must be a finite number, got {v!r}")
        if positive and v <= 0:
            raise self.fail(key, f"must be positive, got {v!r}")
        if low is not None and v < low:
            raise self.fail(key, f"must be at least {low}, got {v!r}")
        if high is not None and v > high:
            raise self.fail(key, f"must be at most {high}, got {v!r}")
        return float(v)

    def count(self, d: Mapping[str, Any], key: str, high: int) -> int:
        v = d.get(key)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v != int(v) or v < 1:
            raise self.fail(key, f"must be a positive whole number, got {v!r}" if key in d else "is missing")
        if v > high:
            raise self.fail(key, f"must be at most {high}, got {int(v)}")
        return int(v)

    def point(self, d: Mapping[str, Any], key: str, default: tuple[float, float] | None = None,
              limit: float = 1e6) -> tuple[float, float]:
        if key not in d:
            if default is None:
                raise self.fail(key, "is missing")
            return default
        v = d[key]
        if not (isinstance(v, list) and len(v) == 2 and all(isinstance(c, (int, float)) and not isinstance(c, bool) for c in v)):
            raise self.fail(key, f"must be a pair of numbers [x, y], got {v!r}")
        if not all(math.isfinite(c) and abs(c) <= limit for c in v):
            raise self.fail(key, f"must be a pair of finite numbers within +-{limit:g}, got {v!r}")
        return float(v[0]), float(v[1])

    def mapping(self, d: Any, key: str) -> Mapping[str, Any]:
        if not isinstance(d, dict):
            raise self.fail(key, f"must be an object, got {type(d).__name__}") if key else SceneError(
                f"scene {self.source}: must be an object, got {type(d).__name__}")
        return d

    def items(self, d: Mapping[str, Any], key: str, high: int) -> list[Any]:
        v = d.get(key, [])
        if not isinstance(v, list):
            raise self.fail(key, f"must be a list, got {type(v).__name__} {v!r}"[:200])
        if len(v) > high:
            raise self.fail(key, f"has {len(v)} entries; at most {high}")
        return v

    def known(self, d: Mapping[str, Any], keys: set[str], what: str) -> None:
        unknown = set(d) - keys
        if unknown:
            at = f" at {self.path}" if self.path else ""
            raise SceneError(f"scene {self.source}: unknown key {', '.join(sorted(map(str, unknown)))} in {what}{at}; "
                             f"expected {', '.join(sorted(keys))}")


_TOP = {"name", "description", "arena", "start", "target", "obstacles", "walls", "pegs", "random_obstacles",
        "obstacle_jitter", "start_jitter", "duration", "boundary_walls"}


def parse_scene(data: Mapping[str, Any], seed: int | None = None, source: str = "<scene>") -> Scene:
    """Validate a scene's JSON data and apply the seed's randomisation.

    Every number must be finite, and the counts stay within :data:`MAX_OBSTACLES`,
    :data:`MAX_WALLS` and :data:`MAX_SHIFTS`; errors name the key by its path.
    """
    r = _Reader(source)
    r.mapping(data, "")
    r.known(data, _TOP, "the scene")
    name = data.get("name", Path(source).stem)
    if not isinstance(name, str) or not name.strip():
        raise r.fail("name", f"must be a non-empty string, got {name!r}")
    aw, ah = r.point(data, "arena", limit=MAX_ARENA)
    if aw <= 0 or ah <= 0:
        raise r.fail("arena", f"must be positive sizes, got {[aw, ah]}")
    rng = np.random.default_rng(seed)

    rs = r.child("start")
    start = rs.mapping(data.get("start", {}), "")
    rs.known(start, {"position", "heading"}, "start")
    sx, sy = rs.point(start, "position")
    heading = rs.number(start, "heading", 0.0)
    rj = r.child("start_jitter")
    jitter = rj.mapping(data.get("start_jitter", {}), "")
    rj.known(jitter, {"position", "heading"}, "start_jitter")
    if seed is not None:
        js = rj.number(jitter, "position", 0.0, low=0.0, high=aw)
        jh = rj.number(jitter, "heading", 0.0, low=0.0, high=2 * math.pi)
        sx, sy = sx + rng.normal(0, js), sy + rng.normal(0, js)
        heading = heading + rng.normal(0, jh)

    if "target" not in data:
        raise r.fail("target", "is missing")
    rt = r.child("target")
    t = rt.mapping(data["target"], "")
    rt.known(t, {"position", "radius", "shifts"}, "target")
    shifts = []
    for i, sh in enumerate(rt.items(t, "shifts", MAX_SHIFTS)):
        ri = rt.child(f"shifts[{i}]")
        ri.mapping(sh, "")
        ri.known(sh, {"time", "position"}, "a shift")
        shifts.append((ri.number(sh, "time", low=0.0), ri.point(sh, "position")))
    target = Target(rt.point(t, "position"), rt.number(t, "radius", 0.2, positive=True), tuple(sorted(shifts)))

    listed = r.items(data, "obstacles", MAX_OBSTACLES)
    obstacles: list[Obstacle] = [_obstacle(o, r.child(f"obstacles[{i}]"), f"obstacle{i}") for i, o in enumerate(listed)]
    pegs = data.get("pegs")
    if pegs is not None:
        rp = r.child("pegs")
        rp.mapping(pegs, "")
        rp.known(pegs, {"rows", "cols", "spacing", "origin", "radius", "height", "stagger"}, "pegs")
        rows = rp.count(pegs, "rows", MAX_OBSTACLES)
        cols = rp.count(pegs, "cols", MAX_OBSTACLES)
        if len(obstacles) + rows * cols > MAX_OBSTACLES:
            raise rp.fail("rows", f"x cols = {rows * cols} pegs; a scene holds at most {MAX_OBSTACLES} obstacles")
        sp = rp.number(pegs, "spacing", positive=True)
        ox, oy = rp.point(pegs, "origin", (0.0, 0.0))
        rad, hgt = rp.number(pegs, "radius", positive=True), rp.number(pegs, "height", 0.3, positive=True)
        stagger = rp.number(pegs, "stagger", 0.0)
        for i in range(rows):
            for j in range(cols):
                x = ox + (j - (cols - 1) / 2) * sp + (stagger * sp if i % 2 else 0.0)
                y = oy + (i - (rows - 1) / 2) * sp
                obstacles.append(Obstacle(f"peg{i}_{j}", "cylinder", (x, y), (rad,), hgt))
    ro = data.get("random_obstacles")
    if ro is not None:
        obstacles += _random_obstacles(r.child("random_obstacles"), ro, obstacles, (aw, ah), (sx, sy, heading),
                                       target, seed)
    oj = r.number(data, "obstacle_jitter", 0.0, low=0.0, high=max(aw, ah))
    if seed is not None and oj > 0:
        obstacles = [
            o if o.movable else replace(o, position=(o.position[0] + rng.normal(0, oj), o.position[1] + rng.normal(0, oj)))
            for o in obstacles
        ]
    names = [o.name for o in obstacles]
    if len(set(names)) != len(names):
        seen: set[str] = set()
        dup = {n for n in names if n in seen or seen.add(n)}  # type: ignore[func-returns-value]
        raise SceneError(f"scene {source}: obstacle names must be unique; repeated: {', '.join(sorted(dup)[:10])}")

    walls: list[Wall] = []
    boundary = data.get("boundary_walls", False)
    if not isinstance(boundary, bool):
        raise r.fail("boundary_walls", f"must be true or false, got {boundary!r}")
    if boundary:
        hw, hh = aw / 2, ah / 2
        corners = [(-hw, -hh), (hw, -hh), (hw, hh), (-hw, hh)]
        for i in range(4):
            walls.append(Wall(f"boundary{i}", corners[i], corners[(i + 1) % 4]))
    for i, w in enumerate(r.items(data, "walls", MAX_WALLS)):
        rw_ = r.child(f"walls[{i}]")
        rw_.mapping(w, "")
        rw_.known(w, {"name", "start", "end", "thickness", "height"}, "a wall")
        a, b = rw_.point(w, "start"), rw_.point(w, "end")
        if a == b:
            raise rw_.fail("end", "must differ from start")
        walls.append(Wall(str(w.get("name", f"wall{i}")), a, b, rw_.number(w, "thickness", 0.05, positive=True),
                          rw_.number(w, "height", 0.3, positive=True)))
    for label, (x, y) in (("start.position", (sx, sy)), ("target.position", target.position)):
        if abs(x) > aw / 2 or abs(y) > ah / 2:
            raise SceneError(f"scene {source}: {label} {[round(x, 3), round(y, 3)]} lies outside the {aw} x {ah} m arena")
    return Scene(
        name=name, arena=(aw, ah), start=(sx, sy, heading), target=target, obstacles=tuple(obstacles),
        walls=tuple(walls), duration=r.number(data, "duration", 30.0, positive=True, high=MAX_DURATION),
        description=str(data.get("description", "")), seed=seed, source=source,
    )


def _random_obstacles(rr: _Reader, ro: Any, placed_before: list[Obstacle], arena: tuple[float, float],
                      start: tuple[float, float, float], target: Target, seed: int | None) -> list[Obstacle]:
    """``random_obstacles``: ``count`` cylinders drawn uniformly in ``region``, clear of the start
    body, the target and each other; refused when they do not fit."""
    rr.mapping(ro, "")
    rr.known(ro, {"count", "radius", "keepout", "height", "region", "clear_behind"}, "random_obstacles")
    count = rr.count(ro, "count", MAX_OBSTACLES - len(placed_before))
    rmin, rmax = rr.point(ro, "radius")
    if not 0 < rmin <= rmax:
        raise rr.fail("radius", f"must be [min, max] with 0 < min <= max, got {[rmin, rmax]}")
    aw, ah = arena
    sx, sy, heading = start
    keepout = rr.number(ro, "keepout", 0.6, low=0.0)
    hgt = rr.number(ro, "height", 0.3, positive=True)
    rw, rh = rr.point(ro, "region", (aw - 0.4, ah - 0.4))
    behind = rr.number(ro, "clear_behind", 2.0, low=0.0)  # keep the start body clear too
    tail = (sx - behind * math.cos(heading), sy - behind * math.sin(heading))
    layout = np.random.default_rng(seed if seed is not None else 0)
    xy = np.array([o.position for o in placed_before], dtype=float).reshape(-1, 2)
    reach = np.array([o.radius for o in placed_before], dtype=float)
    buf_xy, buf_r = np.empty((count, 2)), np.empty(count)
    out: list[Obstacle] = []
    for _ in range(min(200 * count, 200_000)):
        if len(out) == count:
            break
        rad = float(layout.uniform(rmin, rmax))
        x, y = float(layout.uniform(-rw / 2, rw / 2)), float(layout.uniform(-rh / 2, rh / 2))
        if _segment_distance((x, y), (sx, sy), tail) <= keepout + rad:
            continue
        if math.hypot(x - target.position[0], y - target.position[1]) <= keepout + rad:
            continue
        k = len(out)
        if xy.size and np.any(np.hypot(xy[:, 0] - x, xy[:, 1] - y) <= rad + reach + 0.15):
            continue
        if k and np.any(np.hypot(buf_xy[:k, 0] - x, buf_xy[:k, 1] - y) <= rad + buf_r[:k] + 0.15):
            continue
        buf_xy[k], buf_r[k] = (x, y), rad
        out.append(Obstacle(f"rand{k}", "cylinder", (x, y), (rad,), hgt))
    if len(out) < count:
        raise rr.fail("count", f"{count} obstacles do not fit the region with keepout {keepout} m; placed {len(out)}")
    return out


def _obstacle(o: Any, r: _Reader, default_name: str) -> Obstacle:
    r.mapping(o, "")
    r.known(o, {"name", "shape", "position", "radius", "size", "height", "yaw", "movable", "mass"}, "an obstacle")
    shape = o.get("shape", "cylinder")
    if shape not in ("cylinder", "box"):
        raise r.fail("shape", f"must be 'cylinder' or 'box', got {shape!r}")
    if shape == "cylinder":
        size: tuple[float, ...] = (r.number(o, "radius", positive=True),)
    else:
        sx, sy = r.point(o, "size")
        if sx <= 0 or sy <= 0:
            raise r.fail("size", f"must be positive half-extents, got {[sx, sy]}")
        size = (sx, sy)
    movable = o.get("movable", False)
    if not isinstance(movable, bool):
        raise r.fail("movable", f"must be true or false, got {movable!r}")
    return Obstacle(
        name=str(o.get("name", default_name)), shape=shape, position=r.point(o, "position"), size=size,
        height=r.number(o, "height", 0.3, positive=True), yaw=r.number(o, "yaw", 0.0), movable=movable,
        mass=r.number(o, "mass", 1.0, positive=True),
    )


def _segment_distance(p: tuple[float, float], a: tuple[float, float], b: tuple[float, float]) -> float:
    """Distance from point ``p`` to the segment ``a``-``b``."""
    ax, ay = a
    dx, dy = b[0] - ax, b[1] - ay
    n2 = dx * dx + dy * dy
    u = 0.0 if n2 == 0 else max(0.0, min(1.0, ((p[0] - ax) * dx + (p[1] - ay) * dy) / n2))
    return math.hypot(p[0] - ax - u * dx, p[1] - ay - u * dy)
