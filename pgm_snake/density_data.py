"""Training data for the learned densities: closed-loop rollouts in the simulation (Fig. 4.4).

:func:`collect` runs a controller on a training scene for ``trials`` seeds and records, at every
filter update (``update_period``, 0.1 s), what the learned densities condition on and predict:

- ``commanded`` ``[T, J, 2]``: the shape (amplitude, offset per joint) the robot executed since the
  previous update (the filter's state ``x``);
- ``observed`` ``[T, J, 2]``: the shape fitted from the joint angles of the last gait period
  (:class:`pgm_snake.controllers.shape.ShapeFitter`, the filter's observation ``q``; NaN before
  the first fit);
- ``link_poses`` ``[T, J + 1, 3]``, and per link the nearest obstacle's gap (m, from its edge) and
  bearing relative to the link's heading (rad): ``obstacle_gap``, ``obstacle_bearing``
  ``[T, J + 1]`` (the relative pose of Fig. 4.5, :func:`models.densities.relative_posture`; inf
  and 0 without obstacles);
- ``link_contact`` ``[T, J + 1]`` bool: whether each link touched an obstacle (walls not
  counted) at some control step since the previous update (the labels of the learned
  object-link stimulus);
- with ``images``, the sensor images at the update, ``image_lidar`` / ``image_camera``
  ``[T, H, W, 3]`` uint8 (Section 2.1; the camera needs an OpenGL backend), the input of the
  image observation model (:mod:`models.image_density`).

Each trial is one ``trial-NNN.npz`` written atomically; ``manifest.json`` (scene, robot,
controller, seeds, sample counts, files) is rewritten after each trial, so an interrupted
collection keeps its finished trials and the same command resumes it. :func:`load_trials` reads
the trials one at a time (chunks); :func:`density_pairs` turns them into ``(x, y)`` pairs per
density kind.
"""

from __future__ import annotations

import io
import json
import math
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from pgm_snake.controllers.shape import ShapeFitter
from pgm_snake.files import write_bytes_atomic, write_text_atomic
from pgm_snake.runs import check_output_folder, scene_label

__all__ = ["collect", "load_trials", "density_pairs", "image_pairs", "stimulus_pairs", "STIMULUS_RANGE",
           "increment_pairs", "DataError", "is_training_scene", "read_manifest",
           "IMAGES", "split_trials", "Pooled"]

_MANIFEST = "manifest.json"
FORMAT = "pgm-snake density data 1"
#: the time constant (s) of the exploration's perturbation of the executed shape
EXPLORE_TAU = 1.0
#: the sensor images a collection can record (:class:`robots.sim.SensorConfig`'s ``images``)
IMAGES = ("lidar", "camera")


class DataError(ValueError):
    """Collected data that cannot be used: a folder without a manifest, a missing trial file, a kind
    of density the data cannot train, or a scene that is not a training scene."""


def is_training_scene(scene: str) -> bool:
    """Whether ``scene`` (a shipped scene's name or a JSON file) is a training scene: its name
    starts with ``train`` (``train-1``, ``train-2``, ``train-pegs``, ``train-array``, ``train-coach``). The tables
    report on the other scenes, so densities are never learned there."""
    name = scene_label(scene)
    if str(scene).endswith(".json") and Path(scene).is_file():
        try:
            name = str(json.loads(Path(scene).read_text()).get("name", name))
        except (OSError, ValueError):
            pass
    return name.startswith("train")


class _Recorder:
    """Wraps a controller; at each of its updates records the executed and the fitted shape. With
    ``explore`` > 0 the shape each update sets is perturbed before the robot executes it, by an
    Ornstein-Uhlenbeck process per joint and component (stationary std ``explore`` rad, time
    constant ``EXPLORE_TAU`` s, from ``np.random.default_rng(seed)``), so that the data cover the
    shapes the filters' particles visit and not only the ones a controller settles on."""

    def __init__(self, controller: Any, update_period: float, explore: float = 0.0, seed: int = 0,
                 touching: Any = None):
        self.controller, self.period, self.touching = controller, update_period, touching
        self.rows: list[dict[str, np.ndarray]] = []
        self.explore, self.rng = float(explore), np.random.default_rng(seed)
        if self.explore > 0:
            inner = controller.update

            def update(observation: Any) -> None:  # the controller's update, then the exploration
                before = controller.shape
                inner(observation)
                if controller.shape is not before:
                    a = math.exp(-update_period / EXPLORE_TAU)
                    self._noise = a * self._noise + self.explore * math.sqrt(1 - a * a) * self.rng.standard_normal(self._noise.shape)
                    controller.shape = np.asarray(controller.shape, dtype=float) + self._noise

            controller.update = update

    def reset(self, robot: Any, observation: Any) -> None:
        self.controller.reset(robot, observation)
        self._noise = np.zeros((robot.n_joints, 2))
        self.fitter = ShapeFitter(robot.n_joints, omega=self.controller.gait.omega)
        self.fitter.add(observation.time, observation.joint_angles)
        self._executed = np.array(self.controller.shape, dtype=float, copy=True)
        self._next = observation.time + self.period
        self._contact = np.zeros(robot.n_joints + 1, dtype=bool)

    def act(self, observation: Any) -> Any:
        self.fitter.add(observation.time, observation.joint_angles)
        if self.touching is not None:
            self._contact |= self.touching()
        if observation.time + 1e-9 >= self._next:
            self._next += self.period
            q = self.fitter.shape()
            gap, bearing = _obstacle_pose(observation)
            self.rows.append({"time": np.array(observation.time), "commanded": self._executed.copy(),
                              "observed": np.full_like(self._executed, np.nan) if q is None else np.asarray(q, dtype=float),
                              "link_poses": np.asarray(observation.link_poses, dtype=float), "obstacle_gap": gap,
                              "obstacle_bearing": bearing,
                              **({"link_contact": self._contact.copy()} if self.touching is not None else {}),
                              **{f"image_{k}": np.asarray(v, dtype=np.uint8) for k, v in observation.images.items()}})
            if self.touching is not None:
                self._contact = np.zeros_like(self._contact)  # the next interval's contacts
        out = self.controller.act(observation)
        self._executed = np.array(self.controller.shape, dtype=float, copy=True)
        return out

    def __getattr__(self, name: str) -> Any:
        if name == "controller":
            raise AttributeError(name)
        return getattr(self.controller, name)


def _obstacle_pose(obs: Any) -> tuple[np.ndarray, np.ndarray]:
    """Per link: the nearest obstacle's gap (m) and its bearing from the link's heading (rad), Fig.
    4.5's relative posture (:func:`models.densities.relative_posture`)."""
    import torch

    from models.densities import relative_posture

    poses = np.asarray(obs.link_poses, dtype=float)
    n = len(poses)
    obstacles = obs.obstacles
    if not obstacles:
        return np.full(n, np.inf), np.zeros(n)
    centres = torch.as_tensor(np.array([o.position[:2] for o in obstacles], dtype=float))
    radii = torch.as_tensor(np.array([o.radius for o in obstacles], dtype=float))
    p = torch.as_tensor(poses)
    gaps, bearings = relative_posture(p[:, None, :2], p[:, None, 2], centres[None], radii[None])  # [links, K]
    k = gaps.argmin(1)
    rows = torch.arange(n)
    return gaps[rows, k].numpy(), bearings[rows, k].numpy()


def read_manifest(folder: str | Path) -> dict[str, Any]:
    path = Path(folder) / _MANIFEST
    if not path.is_file():
        raise DataError(f"{folder} holds no collected data (no {_MANIFEST}); make it with pgm-snake collect")
    try:
        manifest = json.loads(path.read_text())
    except ValueError as err:
        raise DataError(f"{path} is not valid JSON: {err}") from None
    if manifest.get("format") != FORMAT:
        raise DataError(f"{path} was not written by pgm-snake collect (format {manifest.get('format')!r})")
    return manifest


def collect(scene: str, trials: int, out: str | Path, controller: str = "cenbc", robot: str = "acm-r5",
            seconds: float | None = None, first_seed: int = 0, particles: int | None = None, progress: bool = True,
            explore: float = 0.15, allow_any_scene: bool = False, images: tuple[str, ...] = ()) -> dict[str, Any]:
    """Collect ``trials`` rollouts (seeds ``first_seed ..``) of ``controller`` on the training scene
    ``scene`` into ``out``; returns the manifest. ``explore`` (rad) perturbs the executed shapes
    (:class:`_Recorder`; 0: the controller's own). A folder that already holds some of these trials
    (same scene, robot, controller and exploration) is resumed. ``images`` (any of ``"lidar"``,
    ``"camera"``) also records those sensor images at every update."""
    from pgm_snake.controllers import make_controller
    from pgm_snake.loop import run_loop
    from robots.sim import SensorConfig, SnakeSim

    if not (isinstance(trials, int) and trials >= 1):
        raise DataError(f"trials must be a positive whole number, got {trials!r}")
    if not (isinstance(explore, (int, float)) and math.isfinite(explore) and explore >= 0):
        raise DataError(f"explore must be a non-negative number (rad), got {explore!r}")
    images = tuple(dict.fromkeys(images))
    unknown = [i for i in images if i not in IMAGES]
    if unknown:
        raise DataError(f"unknown image {', '.join(map(repr, unknown))}; the simulation gives {', '.join(IMAGES)}")
    if "camera" in images:
        from robots.sim.rendering import rendering_available

        ok, why = rendering_available()
        if not ok:
            raise DataError(f"the camera images need an OpenGL backend: {why}")
    if not allow_any_scene and not is_training_scene(scene):
        raise DataError(f"{scene!r} is not a training scene: densities are learned on the training scenes (train-1, train-2, "
                        f"train-pegs, train-array, train-coach), never on the scenes the tables report")
    from pgm_snake.controllers.bayesian import BAYESIAN, BAYESIAN_ONLY_SETTINGS, PLAIN_SETTINGS
    from pgm_snake.controllers.registry import DEFAULT_PARTICLES

    folder = Path(out)
    # the filter controllers collect with the plain interaction settings, those the shipped sets were collected with
    settings = ({k: v for k, v in PLAIN_SETTINGS.items() if controller in BAYESIAN or k not in BAYESIAN_ONLY_SETTINGS}
                if controller in DEFAULT_PARTICLES else {})  # the particle filters; BF and PFC take fewer
    setup = {"scene": str(scene), "robot": robot, "controller": controller, "seconds": seconds, "particles": particles,
             "explore": float(explore), "images": list(images), "controller_settings": settings}
    done: dict[str, Any] = {}
    if (folder / _MANIFEST).is_file():
        old = read_manifest(folder)
        # older manifests recorded no images and no controller settings (they were the plain ones)
        before = {k: old.get(k, {"images": [], "controller_settings": settings}.get(k)) for k in setup}
        # a setting a manifest predates had the value the plain settings give it now (sweep 1, the density ratio)
        before["controller_settings"] = {**settings, **(before["controller_settings"] or {})}
        if before != setup:
            raise DataError(f"{folder} holds data of another collection ({before}); choose another --out")
        done = {t["file"]: t for t in old["trials"] if (folder / t["file"]).is_file()}
    else:
        check_output_folder(folder)
        folder.mkdir(parents=True, exist_ok=True)
    manifest: dict[str, Any] = {"format": FORMAT, **setup, "trials": list(done.values()), "complete": False,
                                "fields": {"commanded": "[T, J, 2] executed shape (rad)", "observed": "[T, J, 2] fitted shape (rad)",
                                           "link_poses": "[T, J+1, 3] x, y (m), yaw (rad)",
                                           "obstacle_gap": "[T, J+1] nearest obstacle's gap (m)",
                                           "obstacle_bearing": "[T, J+1] its bearing from the link's heading (rad)",
                                           "link_contact": "[T, J+1] link touched an obstacle since the previous update",
                                           "time": "[T] s",
                                           **{f"image_{k}": "[T, H, W, 3] uint8 sensor image" for k in images}}}
    bar = tqdm(range(first_seed, first_seed + trials), disable=not progress, desc=f"collect {scene_label(scene)}", unit="trial")
    for seed in bar:
        name = f"trial-{seed:03d}.npz"
        if name in done:
            continue
        ctl = make_controller(controller, particles=particles, seed=seed, **settings)
        period = getattr(getattr(ctl, "settings", None), "update_period", 0.1)
        rec = _Recorder(ctl, period, explore, seed)
        sensors = SensorConfig(images=images, image_period=period) if images else None  # images only where recorded
        sim = SnakeSim(robot, scene, seed=seed, sensors=sensors)
        rec.touching = sim.touching_links
        try:
            run_loop(sim, rec, float(seconds or sim.scene.duration), reset_seed=seed)
        finally:
            ctl.close()
            sim.close()
        arrays = {k: np.stack([r[k] for r in rec.rows]) for k in rec.rows[0]} if rec.rows else {}
        buf = io.BytesIO()
        np.savez_compressed(buf, seed=np.array(seed), **arrays)
        write_bytes_atomic(folder / name, buf.getvalue())
        manifest["trials"].append({"file": name, "seed": seed, "updates": len(rec.rows)})
        manifest["samples"] = sum(t["updates"] for t in manifest["trials"])
        write_text_atomic(folder / _MANIFEST, json.dumps(manifest, indent=2) + "\n")
        bar.set_postfix(updates=manifest["samples"])
    manifest["samples"] = sum(t["updates"] for t in manifest["trials"])
    manifest["complete"] = True
    write_text_atomic(folder / _MANIFEST, json.dumps(manifest, indent=2) + "\n")
    return manifest


def load_trials(folder: str | Path) -> Iterator[dict[str, np.ndarray]]:
    """The collected trials one at a time (each a dict of arrays, with its ``seed``)."""
    manifest = read_manifest(folder)
    for t in manifest["trials"]:
        path = Path(folder) / t["file"]
        if not path.is_file():
            raise DataError(f"{path} is listed in the manifest but missing")
        with np.load(path, allow_pickle=False) as z:
            yield {k: z[k] for k in z.files}


def density_pairs(trial: dict[str, np.ndarray], kind: str) -> tuple[np.ndarray, np.ndarray]:
    """``(x, y)`` pairs ``[M, 2]`` of one trial for a density ``kind``:

    - ``"observation"``: ``x`` the executed shape of a joint, ``y`` its fitted shape;
    - ``"inter-link"``: ``x`` a joint's fitted shape, ``y`` a neighbour's (both directions), (5.18);
    - ``"object-link"``: :func:`stimulus_pairs` (``y`` ``[M, 1]`` contact labels);
    - ``"link-constraint"``, ``"stimulus-propagation"``: :func:`increment_pairs`.

    Updates before the first fit (NaN) are dropped."""
    if kind == "object-link":
        return stimulus_pairs(trial)
    if kind in ("link-constraint", "stimulus-propagation"):
        return increment_pairs(trial, near_only=kind == "stimulus-propagation")
    if kind not in ("observation", "inter-link"):
        raise DataError(f"the collected data train the 'observation', 'inter-link', 'object-link', 'link-constraint' and "
                        f"'stimulus-propagation' densities, not {kind!r}")
    if "observed" not in trial:
        return np.zeros((0, 2)), np.zeros((0, 2))
    q, x = trial["observed"], trial["commanded"]
    ok = np.isfinite(q).all(axis=(1, 2)) & np.isfinite(x).all(axis=(1, 2))
    q, x = q[ok], x[ok]
    if kind == "observation":
        return x.reshape(-1, 2), q.reshape(-1, 2)
    a, b = q[:, :-1].reshape(-1, 2), q[:, 1:].reshape(-1, 2)
    return np.concatenate([a, b]), np.concatenate([b, a])


#: the gap (m) up to which a link's posture to its nearest obstacle is a sample of the object-link
#: stimulus: the near set's radius and margin (``SnakeInput``'s defaults, 0.5 + 0.1 m)
STIMULUS_RANGE = 0.6


def stimulus_pairs(trial: dict[str, np.ndarray], max_gap: float = STIMULUS_RANGE) -> tuple[np.ndarray, np.ndarray]:
    """``(x [M, 2], y [M, 1])`` of one trial for the object-link stimulus (4.15): ``x`` a link's
    posture to its nearest obstacle at an update (bearing rad, gap m; Fig. 4.5), ``y`` 1 if the
    link touched an obstacle before the next update, else 0; links farther than ``max_gap`` left
    out. A trial collected before the contacts were recorded is refused by name."""
    if "obstacle_gap" not in trial:
        return np.zeros((0, 2)), np.zeros((0, 1))
    if "link_contact" not in trial:
        raise DataError("the data hold no contact labels (link_contact): collected by an older pgm-snake; collect them again")
    gap, bearing, contact = trial["obstacle_gap"][:-1], trial["obstacle_bearing"][:-1], trial["link_contact"][1:]
    ok = np.isfinite(gap) & (gap <= max_gap)
    return np.stack([bearing[ok], gap[ok]], -1), contact[ok].astype(float)[:, None]


#: the gap (m) within which a link's obstacle makes a pair of increments a stimulus-propagation
#: sample (``SnakeInput``'s default ``reach``)
PROPAGATION_REACH = 0.3


def increment_pairs(trial: dict[str, np.ndarray], near_only: bool = False,
                    reach: float = PROPAGATION_REACH) -> tuple[np.ndarray, np.ndarray]:
    """``(x, y)`` ``[M, 2]`` of one trial for the MNSF's link constraint (4.15): ``x`` joint ``l``'s
    executed shape increment between consecutive updates ``v^l``, ``y`` joint ``l + 1``'s
    (the head-side neighbour first, as (4.15) writes ``p(v^{l+1} | v^l)``). ``near_only``: only the
    pairs whose joint ``l + 1`` drives a link within ``reach`` of an obstacle at the first update
    (the stimulus propagation)."""
    x = trial.get("commanded")
    if x is None or len(x) < 2:
        return np.zeros((0, 2)), np.zeros((0, 2))
    v = np.diff(x, axis=0)  # [T-1, J, 2]
    a, b = v[:, :-1], v[:, 1:]
    keep = np.isfinite(a).all(-1) & np.isfinite(b).all(-1)
    if near_only:
        keep &= trial["obstacle_gap"][:-1, 2:] <= reach  # joint l+1 drives link l+2
    return a[keep], b[keep]


def image_pairs(trial: dict[str, np.ndarray], image: str = "lidar") -> tuple[np.ndarray, np.ndarray]:
    """``(images [M, H, W, 3] uint8, shapes [M, J, 2])`` of one trial: each update's sensor image
    and the shape the robot executed (the image observation model's input and output, Section
    4.2.4). A trial collected without ``image`` is refused by name."""
    key = f"image_{image}"
    if key not in trial:
        if "commanded" not in trial:
            return np.zeros((0, 1, 1, 3), dtype=np.uint8), np.zeros((0, 1, 2))
        raise DataError(f"the data hold no {image} images (collected without --images {image})")
    x = trial["commanded"]
    ok = np.isfinite(x).all(axis=(1, 2))
    return trial[key][ok], x[ok]


def split_trials(n: int) -> tuple[list[int], list[int], list[int]]:
    """Trial indices for training, validation and test: the last fifth (at least one) tests, every
    fifth of the rest validates (at least one when two or more remain).

    >>> split_trials(25)
    ([0, 1, 2, 3, 5, 6, 7, 8, 10, 11, 12, 13, 15, 16, 17, 18], [4, 9, 14, 19], [20, 21, 22, 23, 24])
    >>> split_trials(3)
    ([0], [1], [2])
    """
    if n < 3:
        raise DataError(f"fitting a density needs at least 3 collected trials (training, validation, test), got {n}")
    n_test = max(1, n // 5)
    rest = list(range(n - n_test))
    val = [i for i in rest if i % 5 == 4] or [rest[-1]]
    train = [i for i in rest if i not in val]
    return train, val, list(range(n - n_test, n))


class Pooled:
    """One or more collections (folders :func:`collect` wrote, of one robot) pooled for fitting:
    :func:`split_trials` applied to each collection, so every scene is in the training, validation
    and test sets. ``train``/``validation``/``test`` are ``(collection, trial)`` pairs; ``trials``
    maps them to the loaded trials; :meth:`record` is what a density's manifest says of its data."""

    def __init__(self, data: str | Path | Sequence[str | Path]):
        self.folders = [Path(d) for d in data] if isinstance(data, (list, tuple)) else [Path(data)]
        if not self.folders:
            raise DataError("no data folders given")
        self.manifests = [read_manifest(f) for f in self.folders]
        robots = sorted({m["robot"] for m in self.manifests})
        if len(robots) > 1:
            raise DataError(f"the data folders hold different robots ({', '.join(robots)}); pool one robot's data")
        self.trials = {(k, i): t for k, f in enumerate(self.folders) for i, t in enumerate(load_trials(f))}
        self.train: list[tuple[int, int]] = []
        self.validation: list[tuple[int, int]] = []
        self.test: list[tuple[int, int]] = []
        for k, m in enumerate(self.manifests):
            tr, va, te = split_trials(len(m["trials"]))
            self.train += [(k, i) for i in tr]
            self.validation += [(k, i) for i in va]
            self.test += [(k, i) for i in te]

    def record(self, samples: dict[str, int]) -> dict[str, Any]:
        one = len(self.folders) == 1

        def keys(part: list[tuple[int, int]]) -> list[Any]:
            return [i for _, i in part] if one else [f"{k}:{i}" for k, i in part]

        ms = self.manifests
        return {"folder": str(self.folders[0]) if one else [str(f) for f in self.folders],
                "scene": "+".join(m["scene"] for m in ms), "robot": ms[0]["robot"],
                "controller": "+".join(sorted({m["controller"] for m in ms})),
                "seeds": [t["seed"] for t in ms[0]["trials"]] if one else {m["scene"]: [t["seed"] for t in m["trials"]] for m in ms},
                "split": {"train": keys(self.train), "validation": keys(self.validation), "test": keys(self.test)},
                "samples": samples}
