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

__all__ = ["Obstacle", "Wall", "Target", "Scene", "SCENE_DIR", "scene_names", "load_scene", "parse_scene"]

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
class _Reader:
    def __init__(self, where: str):
        self.where = where

    def fail(self, key: str, msg: str) -> SceneError:
        return SceneError(f"{self.where}: {key} {msg}")

    def number(self, d: Mapping[str, Any], key: str, default: float | None = None, positive: bool = False,
               low: float | None = None) -> float:
        if key not in d:
            if default is None:
                raise self.fail(key, "is missing")
            return default
        v = d[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise self.fail(key, f"must be a number, got {v!r}")
        if positive and v <= 0:
            raise self.fail(key, f"must be positive, got {v!r}")
        if low is not None and v < low:
            raise self.fail(key, f"must be at least {low}, got {v!r}")
        return float(v)

    def point(self, d: Mapping[str, Any], key: str, default: tuple[float, float] | None = None) -> tuple[float, float]:
        if key not in d:
            if default is None:
                raise self.fail(key, "is missing")
            return default
        v = d[key]
        if not (isinstance(v, list) and len(v) == 2 and all(isinstance(c, (int, float)) and not isinstance(c, bool) for c in v)):
            raise self.fail(key, f"must be a pair of numbers [x, y], got {v!r}")
        return float(v[0]), float(v[1])

    def mapping(self, d: Any, key: str) -> Mapping[str, Any]:
        if not isinstance(d, dict):
            raise self.fail(key, f"must be an object, got {type(d).__name__}")
        return d

    def known(self, d: Mapping[str, Any], keys: set[str], what: str) -> None:
        unknown = set(d) - keys
        if unknown:
            raise SceneError(f"{self.where}: unknown key {', '.join(sorted(unknown))} in {what}; expected {', '.join(sorted(keys))}")


_TOP = {"name", "description", "arena", "start", "target", "obstacles", "walls", "pegs", "random_obstacles",
        "obstacle_jitter", "start_jitter", "duration", "boundary_walls"}


def parse_scene(data: Mapping[str, Any], seed: int | None = None, source: str = "<scene>") -> Scene:
    """Validate a scene's JSON data and apply the seed's randomisation."""
    r = _Reader(f"scene {source}")
    r.mapping(data, "the scene")
    r.known(data, _TOP, "the scene")
    name = data.get("name", Path(source).stem)
    if not isinstance(name, str) or not name:
        raise r.fail("name", f"must be a non-empty string, got {name!r}")
    aw, ah = r.point(data, "arena")
    if aw <= 0 or ah <= 0:
        raise r.fail("arena", f"must be positive sizes, got {[aw, ah]}")
    rng = np.random.default_rng(seed)

    start = r.mapping(data.get("start", {}), "start")
    r.known(start, {"position", "heading"}, "start")
    sx, sy = r.point(start, "position")
    heading = r.number(start, "heading", 0.0)
    jitter = r.mapping(data.get("start_jitter", {}), "start_jitter")
    r.known(jitter, {"position", "heading"}, "start_jitter")
    if seed is not None:
        js = r.number(jitter, "position", 0.0, low=0.0)
        jh = r.number(jitter, "heading", 0.0, low=0.0)
        sx, sy = sx + rng.normal(0, js), sy + rng.normal(0, js)
        heading = heading + rng.normal(0, jh)

    t = r.mapping(data.get("target"), "target") if "target" in data else None
    if t is None:
        raise r.fail("target", "is missing")
    r.known(t, {"position", "radius", "shifts"}, "target")
    shifts = []
    for i, s in enumerate(t.get("shifts", [])):
        rs = _Reader(f"scene {source}: target.shifts[{i}]")
        rs.mapping(s, "the shift")
        rs.known(s, {"time", "position"}, "a shift")
        shifts.append((rs.number(s, "time", low=0.0), rs.point(s, "position")))
    target = Target(r.point(t, "position"), r.number(t, "radius", 0.2, positive=True), tuple(sorted(shifts)))

    obstacles: list[Obstacle] = []
    for i, o in enumerate(data.get("obstacles", [])):
        obstacles.append(_obstacle(o, f"obstacles[{i}]", source, f"obstacle{i}"))
    pegs = data.get("pegs")
    if pegs is not None:
        rp = _Reader(f"scene {source}: pegs")
        rp.mapping(pegs, "pegs")
        rp.known(pegs, {"rows", "cols", "spacing", "origin", "radius", "height", "stagger"}, "pegs")
        rows, cols = int(rp.number(pegs, "rows", positive=True)), int(rp.number(pegs, "cols", positive=True))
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
        rr = _Reader(f"scene {source}: random_obstacles")
        rr.mapping(ro, "random_obstacles")
        rr.known(ro, {"count", "radius", "keepout", "height", "region", "clear_behind"}, "random_obstacles")
        count = int(rr.number(ro, "count", positive=True))
        rmin, rmax = rr.point(ro, "radius")
        if not 0 < rmin <= rmax:
            raise rr.fail("radius", f"must be [min, max] with 0 < min <= max, got {[rmin, rmax]}")
        keepout = rr.number(ro, "keepout", 0.6, low=0.0)
        hgt = rr.number(ro, "height", 0.3, positive=True)
        rw, rh = rr.point(ro, "region", (aw - 0.4, ah - 0.4))
        behind = rr.number(ro, "clear_behind", 2.0, low=0.0)  # keep the start body clear too
        tail = (sx - behind * math.cos(heading), sy - behind * math.sin(heading))
        layout = np.random.default_rng(seed if seed is not None else 0)
        placed = 0
        for _ in range(200 * count):
            if placed == count:
                break
            rad = float(layout.uniform(rmin, rmax))
            x, y = float(layout.uniform(-rw / 2, rw / 2)), float(layout.uniform(-rh / 2, rh / 2))
            clear = _segment_distance((x, y), (sx, sy), tail) > keepout + rad and math.hypot(x - target.position[0], y - target.position[1]) > keepout + rad
            clear = clear and all(math.hypot(x - o.position[0], y - o.position[1]) > rad + o.radius + 0.15 for o in obstacles)
            if clear:
                obstacles.append(Obstacle(f"rand{placed}", "cylinder", (x, y), (rad,), hgt))
                placed += 1
        if placed < count:
            raise rr.fail("count", f"{count} obstacles do not fit the region with keepout {keepout} m; placed {placed}")
    oj = r.number(data, "obstacle_jitter", 0.0, low=0.0)
    if seed is not None and oj > 0:
        obstacles = [
            o if o.movable else replace(o, position=(o.position[0] + rng.normal(0, oj), o.position[1] + rng.normal(0, oj)))
            for o in obstacles
        ]
    names = [o.name for o in obstacles]
    dup = {n for n in names if names.count(n) > 1}
    if dup:
        raise SceneError(f"scene {source}: obstacle names must be unique; repeated: {', '.join(sorted(dup))}")

    walls: list[Wall] = []
    if data.get("boundary_walls", False):
        hw, hh = aw / 2, ah / 2
        corners = [(-hw, -hh), (hw, -hh), (hw, hh), (-hw, hh)]
        for i in range(4):
            walls.append(Wall(f"boundary{i}", corners[i], corners[(i + 1) % 4]))
    for i, w in enumerate(data.get("walls", [])):
        rw_ = _Reader(f"scene {source}: walls[{i}]")
        rw_.mapping(w, "the wall")
        rw_.known(w, {"name", "start", "end", "thickness", "height"}, "a wall")
        a, b = rw_.point(w, "start"), rw_.point(w, "end")
        if a == b:
            raise rw_.fail("end", "must differ from start")
        walls.append(Wall(w.get("name", f"wall{i}"), a, b, rw_.number(w, "thickness", 0.05, positive=True),
                          rw_.number(w, "height", 0.3, positive=True)))
    for label, (x, y) in (("start.position", (sx, sy)), ("target.position", target.position)):
        if abs(x) > aw / 2 or abs(y) > ah / 2:
            raise r.fail(label, f"{[round(x, 3), round(y, 3)]} lies outside the {aw} x {ah} m arena")
    return Scene(
        name=name, arena=(aw, ah), start=(sx, sy, heading), target=target, obstacles=tuple(obstacles),
        walls=tuple(walls), duration=r.number(data, "duration", 30.0, positive=True),
        description=str(data.get("description", "")), seed=seed, source=source,
    )


def _obstacle(o: Any, key: str, source: str, default_name: str) -> Obstacle:
    r = _Reader(f"scene {source}: {key}")
    r.mapping(o, key)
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
