"""Closed-loop runs in the simulation and comparisons between controllers over seeds.

:func:`run_in_simulation` runs one controller on one scene and seed, and writes a run folder
(``config.json`` marked complete only at the end, ``metrics.json``, ``trajectory.npz``,
``top_view.png``, ``joints.png``, ``shape.png``), each file atomically; an interrupted run
leaves a valid folder marked partial. :func:`compare` runs several controllers over seeds and
summarises each metric with its mean and a 95 % confidence interval (Student's t).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from collections.abc import Iterable, Sequence
from contextlib import closing
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from inference.compile import CompiledFilter
from pgm_snake.controllers import CONTROLLERS, NO_PARTICLES, make_controller
from pgm_snake.controllers.bayesian import BAYESIAN_ONLY_SETTINGS, JOINT_STATE_SETTINGS
from pgm_snake.files import write_text_atomic
from pgm_snake.loop import LoopStats, run_loop
from pgm_snake.processes import in_processes
from pgm_snake.runs import check_output_folder, deferred_signals, open_run_folder, safe_name, scene_label

__all__ = ["run_defaults", "RunSpec", "RunsInterrupted", "run_in_simulation", "run_many", "compare", "summarise", "format_table", "METRICS"]

#: the columns of a comparison: (key in a run's metrics, heading, format)
METRICS: tuple[tuple[str, str, str], ...] = (
    ("success", "success", "{:.0%}"),
    ("gait_cycles", "cycles", "{:.1f}"),
    ("unexpected_collisions", "collisions", "{:.1f}"),
    ("collisions_successful", "collisions, successful runs", "{:.1f}"),  # the runs that reached the target only
    ("time_to_target", "time to target (s)", "{:.1f}"),
    ("path_length", "path (m)", "{:.2f}"),
    ("rmse_to_reference", "RMSE (m)", "{:.3f}"),
    ("compute_ms_mean", "compute (ms/step)", "{:.3f}"),
    ("realtime_factor", "x real time", "{:.1f}"),
)


@dataclass(frozen=True)
class RunSpec:
    """One closed-loop run: a controller on a scene with a robot and a seed; ``seconds`` defaults to
    the scene's duration, ``particles`` to the thesis's sample size for the controller."""

    controller: str
    scene: str = "peg-array"
    robot: str = "acm-r5"
    seed: int = 0
    seconds: float | None = None
    particles: int | None = None
    params: dict[str, float] = field(default_factory=dict)
    settings: dict[str, Any] = field(default_factory=dict)
    hide_obstacles: bool = False  # the ablation: the physics keeps the obstacles, the controller never sees them
    joints: int | None = None  # the robot's joints (None: the preset's), e.g. Table 7.2's 10-link snake
    # the scene's walls sensed as obstacles too (robots.sim.SensorConfig(walls=True)); the default since
    # CenBC scores its obstacles along the horizon, which the corridor needs (docs/results/swept-corridor-walls.md)
    sense_walls: bool = True

    def robot_spec(self) -> Any:
        """The robot to simulate: the preset, with ``joints`` joints where given (``ValueError`` if it cannot have them)."""
        if self.joints is None:
            return self.robot
        from robots.errors import PresetError
        from robots.sim.presets import make_robot

        try:
            return make_robot(self.robot, n_joints=self.joints)
        except PresetError as err:
            raise ValueError(str(err)) from None

    def label(self) -> str:
        """A name for the run's folder, safe as one path component (``decbc-peg-array-acm-r5-seed0``)."""
        n = f"n{self.particles}" if self.particles else ""
        return safe_name(self.controller, n, scene_label(self.scene), self.robot, f"joints{self.joints}" if self.joints else "",
                         f"seed{self.seed}", "" if self.sense_walls else "walls-unsensed",
                         "obstacles-hidden" if self.hide_obstacles else "")


class ObstaclesHidden:
    """A controller that sees every observation without its obstacles (the robot and the physics
    keep them): the ablation that shows whether a controller's obstacle terms change what it does.
    Everything else is the wrapped controller's."""

    def __init__(self, controller: Any):
        self.controller = controller

    @staticmethod
    def _hidden(obs: Any) -> Any:
        from dataclasses import replace

        return replace(obs, objects=tuple(o for o in obs.objects if o.kind != "obstacle"))

    def reset(self, robot: Any, observation: Any) -> None:
        self.controller.reset(robot, self._hidden(observation))

    def act(self, observation: Any) -> Any:
        return self.controller.act(self._hidden(observation))

    def __getattr__(self, name: str) -> Any:
        if name == "controller":
            raise AttributeError(name)
        return getattr(self.controller, name)


def _config(spec: RunSpec, controller, seconds: float) -> dict[str, Any]:
    out: dict[str, Any] = {"controller": spec.controller, "description": CONTROLLERS[spec.controller], **asdict(spec),
                           "seconds": seconds}
    for attr in ("particles",):
        if hasattr(controller, attr):
            out[attr] = getattr(controller, attr)
    settings = getattr(controller, "settings", None)
    if settings is not None:
        out["settings"] = {k: v for k, v in asdict(settings).items() if k != "params"}
        out["particles"] = getattr(settings, "particles", out.get("particles"))
    if hasattr(controller, "density_params"):
        out["params"] = controller.density_params()
    elif hasattr(controller, "params"):
        out["params"] = dict(controller.params)
    if getattr(controller, "learned", None):
        from pgm_snake.learned_densities import describe_set

        out["learned_densities"] = describe_set(controller.learned)
    filt = getattr(controller, "filter", None)
    if isinstance(filt, CompiledFilter):
        out["weight_update"] = list(filt.factors)
        out["checked_claims"] = list(filt.checked_claims)
        out["densities"] = {family: {"density": type(p).__name__, **{k: v for k, v in p.as_dict().items()
                                                                      if isinstance(v, (int, float, tuple))}}
                            for family, p in filt.parameters.items()}
    return out


def with_images(sensors: Any, images: tuple[str, ...], period: float = 0.0) -> Any:
    """``sensors`` (a :class:`robots.sim.SensorConfig` or None) with ``images`` added; where none
    were asked for, they are made every ``period`` s (the controller's update period: the
    controller reads no others)."""
    if not images:
        return sensors
    from dataclasses import replace

    from robots.sim import SensorConfig

    base = sensors if sensors is not None else SensorConfig()
    added = replace(base, images=tuple(dict.fromkeys((*base.images, *images))))
    return added if base.images else replace(added, image_period=float(period))


def run_in_simulation(spec: RunSpec, out: str | Path | None = None, progress: bool = False, sensors=None,
                      controller=None, on_step=None) -> dict[str, Any]:
    """Run ``spec`` and return its metrics (the simulation's, the loop's and the controller's);
    with ``out``, write the run folder there. ``controller`` may be given ready-made."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # one core per run (a comparison runs several in parallel); restored below
    try:
        return _run(spec, out, progress, sensors, controller, on_step)
    finally:
        torch.set_num_threads(threads)


def _run(spec: RunSpec, out, progress: bool, sensors, controller, on_step) -> dict[str, Any]:
    from pgm_snake.simulate import write_run
    from robots.sim import SnakeSim
    from robots.sim.metrics import compute_metrics

    folder = open_run_folder(out, {"controller": spec.controller, **asdict(spec)}) if out is not None else None
    if controller is None:
        controller = make_controller(spec.controller, particles=spec.particles, seed=spec.seed, params=spec.params or None,
                                     **spec.settings)
    period = getattr(getattr(controller, "settings", None), "update_period", 0.0)
    if sensors is not None or spec.sense_walls:  # the spec says whether the walls are sensed, whatever ``sensors`` says
        from dataclasses import replace

        from robots.sim import SensorConfig

        sensors = replace(sensors if sensors is not None else SensorConfig(), walls=spec.sense_walls)
    sim = SnakeSim(spec.robot_spec(), spec.scene, seed=spec.seed, sensors=with_images(sensors, getattr(controller, "sensor_images", ()), period))
    try:
        seconds = float(spec.seconds or sim.scene.duration)
        if spec.hide_obstacles:
            controller = ObstaclesHidden(controller)
        stats = LoopStats()
        try:
            run_loop(sim, controller, seconds, reset_seed=spec.seed, progress=progress, stats=stats, on_step=on_step)
            config = _config(spec, controller, seconds)
            metrics = _metrics(sim, stats, controller, compute_metrics)
            if folder is not None:
                write_run(folder, sim, metrics, config, complete=True, shapes=controller.history,
                          spreads=getattr(controller, "factor_spreads", None))
        except KeyboardInterrupt as stop:  # in the loop or while its results are written: a valid partial folder
            if folder is not None:
                with deferred_signals():
                    stats.interrupted = True
                    config = {**_config(spec, controller, seconds), "interrupted_at": sim.time,
                              "stopped_by": getattr(stop, "signal", "SIGINT")}
                    metrics = _metrics(sim, stats, controller, compute_metrics, reference=False) if stats.steps else None
                    write_run(folder, sim, metrics, config, complete=False, shapes=controller.history, plots=False)
            raise
        metrics["label"] = spec.label()
        return metrics
    finally:
        if controller is not None:
            controller.close()
        sim.close()


def _metrics(sim, stats: LoopStats, controller, compute_metrics, reference: bool = True) -> dict[str, Any]:
    """The run's metrics; ``reference=False`` (an interrupted run, which must end at once) leaves out
    the RMSE to the reference path, the one metric that costs seconds on a long run."""
    m = compute_metrics(sim.trajectory, sim.scene, omega=controller.gait.omega, reference=reference).as_dict()
    m.update(stats.summary())
    m["filter_updates"] = getattr(controller, "updates", 0)
    m["mean_amplitude"] = mean_amplitude(controller)
    filt = getattr(controller, "filter", None)
    m["degenerate_steps"] = int(getattr(filt, "degenerate_steps", 0)) if filt is not None else 0
    m.update(spread_metrics(getattr(controller, "factor_spreads", None)))
    if getattr(controller, "learned", None):  # learned densities: how often an input fell outside their training range
        m.update({f"learned_{k}_out_of_range": v for k, v in controller.learned_out_of_range().items()})
    return m


def mean_amplitude(controller) -> float:
    """The gait's amplitude the controller commanded (rad), averaged over its shape updates and its
    joints; the gait's own where it never changed the shape. Whether the wave narrows near the
    obstacles shows in this against the same controller's runs with the obstacles hidden (issue 12).

    >>> from pgm_snake.controllers import make_controller
    >>> mean_amplitude(make_controller("serpenoid"))
    0.6
    """
    history = getattr(controller, "history", None)
    if not history:
        return float(controller.gait.amplitude)
    return float(np.mean([shape[:, 0].mean() for _, shape in history]))


#: a factor whose spread over the particles stays under this (nats) barely moves the weights
SPREAD_THRESHOLD = 0.1


def spread_metrics(spreads: Sequence[tuple[float, dict[str, float]]] | None) -> dict[str, float]:
    """Per factor of the filter's weight update, over the run's updates: the median, 90th
    percentile and largest spread over the particles (nats, :func:`inference.base.factor_spread`)
    and the share of updates in which it exceeded :data:`SPREAD_THRESHOLD`.

    >>> spread_metrics([(0.0, {"input": 0.0}), (0.1, {"input": 0.5})])["spread_input_over_0.1"]
    0.5
    """
    if not spreads:
        return {}
    kinds = sorted({k for _, d in spreads for k in d})
    out: dict[str, float] = {}
    for k in kinds:
        v = np.array([d[k] for _, d in spreads if k in d], dtype=float)
        out[f"spread_{k}_median"] = float(np.median(v))
        out[f"spread_{k}_p90"] = float(np.percentile(v, 90))
        out[f"spread_{k}_max"] = float(v.max())
        out[f"spread_{k}_over_{SPREAD_THRESHOLD:g}"] = float(np.mean(v > SPREAD_THRESHOLD))
    return out


#: density parameters added after runs were stored, at the default that leaves every step unchanged
#: (``reach_a = 0``: the attraction (3.13) everywhere; ``weight_r = 1``: the repulsion (3.14) untempered;
#: ``follow_lag = 0``: the head filters' followers take the head's shape at once in the prediction)
_ADDED_LATER: dict[str, float] = {"reach_a": 0.0, "weight_r": 1.0, "follow_lag": 0.0}
#: interaction settings added after runs were stored, likewise (``clearance="centre"``: the gaps from
#: the links' centres, as before the setting existed)
_SETTINGS_ADDED_LATER: dict[str, Any] = {"clearance": "centre"}


def run_defaults(controller: str | None = None) -> dict[str, Any]:
    """What a spec leaves to the toolkit's defaults: the density parameters and which of them scale
    with the robot's links, the controllers' interaction settings, the kinematic model's measured gains, and the physics engine's version
    (the closed loop is chaotic: another MuJoCo gives other figures per seed); for ``controller``,
    also its own density parameters where it has any (``CONTROLLER_PARAMS``: they invalidate its
    stored runs only). A stored run counts only while these are unchanged."""
    import mujoco

    from models.kinematics import SnakeGeometry
    from pgm_snake.controllers.bayesian import (
        CONTROLLER_DEFAULTS,
        CONTROLLER_PARAMS,
        DEFAULT_PARAMS,
        INTERACTION_DEFAULTS,
        LENGTH_PARAMS,
        PLAIN_SETTINGS,
    )
    from pgm_snake.gait_calibration import MEASURED_GAINS

    # a parameter added later whose default leaves the step exactly as it was is left out, so that
    # runs stored before it existed stay valid (as _spec_record does for the spec's fields)
    params = {k: v for k, v in DEFAULT_PARAMS.items() if _ADDED_LATER.get(k, object()) != v}
    interaction, plain = ({k: v for k, v in d.items() if _SETTINGS_ADDED_LATER.get(k, object()) != v}
                          for d in (INTERACTION_DEFAULTS, PLAIN_SETTINGS))
    own = {"controller_params": CONTROLLER_PARAMS[controller]} if controller in CONTROLLER_PARAMS else {}
    return json.loads(json.dumps({"params": params, "lengths": LENGTH_PARAMS, "interaction": interaction, "plain": plain,
                                  "controller_interaction": CONTROLLER_DEFAULTS,
                                  "gains": MEASURED_GAINS, "geometry": asdict(SnakeGeometry(n_joints=1)),
                                  "mujoco": mujoco.__version__, **own}))


def _spec_record(spec: RunSpec) -> dict[str, Any]:
    """``spec`` as stored with a finished run; a field at the value that runs stored before it
    existed had (``joints=None``, ``sense_walls=False``) is left out, so that their stores stay valid."""
    d = asdict(spec)
    if d.get("joints") is None:
        d.pop("joints", None)
    if not d.get("sense_walls"):
        d.pop("sense_walls", None)
    return d


def _stored_path(store: Path, spec: RunSpec) -> Path:
    """Where a finished run of ``spec`` is kept: its label and a digest of the whole spec and of
    the defaults it relies on."""
    key = {"spec": _spec_record(spec), "defaults": run_defaults(spec.controller)}
    digest = hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:10]
    return store / f"{spec.label()}-{digest}.json"


def _load_stored(store: Path, spec: RunSpec) -> dict[str, Any] | None:
    path = _stored_path(store, spec)
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return None  # not run yet (or unreadable: run again)
    same = (isinstance(data, dict) and data.get("spec") == json.loads(json.dumps(_spec_record(spec)))
            and data.get("defaults") == run_defaults(spec.controller))
    return data["metrics"] if same else None


ENGINES = ("local", "ray")


def run_many(specs: Sequence[RunSpec], jobs: int = 1, progress: bool = True, store: str | Path | None = None,
             engine: str = "local") -> list[dict[str, Any]]:
    """Run specs (in ``jobs`` processes when > 1); returns their metrics in the order of ``specs``.

    ``engine="ray"`` runs them as Ray tasks instead (one core each, ``jobs`` at most at once), on
    the cluster ``RAY_ADDRESS`` names or a local Ray (``pip install 'pgm-snake[cluster]'``).

    With ``store`` (a folder), each finished run is written there as it completes (atomically,
    one JSON file per run), and runs already there are not run again: an interrupted comparison
    resumes where it stopped. On an interrupt the finished runs stay on disk and
    :class:`RunsInterrupted` says how many.
    """
    from tqdm import tqdm

    folder = check_output_folder(store, "the runs folder") if store is not None else None
    results: dict[int, dict[str, Any]] = {}
    if folder is not None:
        for i, spec in enumerate(specs):
            stored = _load_stored(folder, spec)
            if stored is not None:
                results[i] = stored
    todo = [i for i in range(len(specs)) if i not in results]
    bar = tqdm(total=len(specs), initial=len(results), disable=not progress, desc="runs", unit="run")

    def keep(i: int, metrics: dict[str, Any]) -> None:
        results[i] = metrics
        if folder is not None:
            write_text_atomic(_stored_path(folder, specs[i]), json.dumps({"spec": _spec_record(specs[i]), "defaults": run_defaults(specs[i].controller),
                                                                       "metrics": metrics}, indent=1))
        bar.update(1)

    if engine not in ENGINES:
        raise ValueError(f"engine must be one of {', '.join(ENGINES)}, got {engine!r}")
    try:
        if engine == "ray":
            _run_on_ray(specs, todo, jobs, keep)
        else:
            with closing(in_processes(run_in_simulation, [specs[i] for i in todo], jobs)) as done:
                for k, metrics in done:
                    keep(todo[k], metrics)
    except KeyboardInterrupt as stop:
        raise RunsInterrupted(len(results), len(specs), folder, getattr(stop, "signal", "SIGINT")) from None
    finally:
        bar.close()
    return [results[i] for i in range(len(specs))]


def _run_on_ray(specs: Sequence[RunSpec], todo: list[int], jobs: int, keep) -> None:
    """The runs ``todo`` as Ray tasks, at most ``jobs`` at once, each kept as it completes."""
    try:
        import ray
    except ImportError as err:
        raise ValueError(f"engine 'ray' needs Ray ({err}); pip install 'pgm-snake[cluster]'") from None
    if not ray.is_initialized():
        address = os.environ.get("RAY_ADDRESS")
        local = {} if address else {"num_cpus": max(jobs, 1), "object_store_memory": 256 * 2**20}
        ray.init(address=address, include_dashboard=False, log_to_driver=False, configure_logging=False, **local)
    task = ray.remote(num_cpus=1, max_retries=1)(run_in_simulation)
    waiting: dict[Any, int] = {}
    queue = list(todo)
    try:
        while queue or waiting:
            while queue and len(waiting) < max(jobs, 1):
                i = queue.pop(0)
                waiting[task.remote(specs[i])] = i
            done, _ = ray.wait(list(waiting), num_returns=1)
            for ref in done:
                keep(waiting.pop(ref), ray.get(ref))
    except BaseException:
        for ref in waiting:
            ray.cancel(ref, force=True)
        raise


class RunsInterrupted(KeyboardInterrupt):
    """A batch of runs was interrupted; ``done`` of ``total`` finished (kept in ``store`` if given)."""

    def __init__(self, done: int, total: int, store: Path | None, signal: str = "SIGINT"):
        kept = f"; they are kept in {store} and the same command resumes from them" if store is not None else ""
        super().__init__(f"{signal}: {done} of {total} runs finished{kept}")
        self.done, self.total, self.store, self.signal = done, total, store, signal


def _ci(values: Iterable[float | None]) -> tuple[float, float, int]:
    """(mean, half-width of the 95 % interval, n) over the values that are not None."""
    from scipy import stats

    v = np.array([float(x) for x in values if x is not None], dtype=float)
    if v.size == 0:
        return math.nan, math.nan, 0
    if v.size == 1:
        return float(v[0]), math.nan, 1
    half = float(stats.t.ppf(0.975, v.size - 1) * v.std(ddof=1) / math.sqrt(v.size))
    return float(v.mean()), half, int(v.size)


def _wilson(values: Iterable[bool | None]) -> tuple[float, float, int]:
    """(rate, half-width of the 95 % Wilson interval around its centre, n) for a success rate."""
    v = [bool(x) for x in values if x is not None]
    n = len(v)
    if n == 0:
        return math.nan, math.nan, 0
    p, z = sum(v) / n, 1.959964
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return p, half, n


def _metric(run: dict[str, Any], name: str) -> Any:
    """A run's value of metric ``name``; ``collisions_successful`` is its collisions where it reached
    the target and None (left out of the mean) where it did not."""
    if name == "collisions_successful":
        return run.get("unexpected_collisions") if run.get("success") else None
    return run.get(name)


def summarise(runs: Sequence[dict[str, Any]], by: str = "controller") -> list[dict[str, Any]]:
    """Per group (``by``: a key of the runs), the mean, 95 % half-width and count of every metric
    in :data:`METRICS` (Student's t; the success rate takes a Wilson interval); ``time_to_target``
    and ``collisions_successful`` are averaged over the successful runs only."""
    groups: dict[Any, list[dict[str, Any]]] = {}
    for r in runs:
        groups.setdefault(r[by], []).append(r)
    rows = []
    for key, rs in groups.items():
        row: dict[str, Any] = {by: key, "runs": len(rs)}
        for m, _, _ in METRICS:
            mean, half, n = (_wilson if m == "success" else _ci)(_metric(r, m) for r in rs)
            row[m] = {"mean": mean, "ci95": half, "n": n}
        rows.append(row)
    return rows


def format_table(rows: Sequence[dict[str, Any]], by: str = "controller", markdown: bool = True) -> str:
    """A table of :func:`summarise` rows: ``mean +- half-width`` (95 %)."""
    heads = [by, "runs", *(h for _, h, _ in METRICS)]
    lines = []
    for row in rows:
        cells = [str(row[by]), str(row["runs"])]
        for m, _, fmt in METRICS:
            c = row[m]
            if c["n"] == 0:
                cells.append("-")
                continue
            text = fmt.format(c["mean"])
            if c["n"] > 1 and not math.isnan(c["ci95"]):
                text += " ± " + fmt.format(c["ci95"]).rstrip("%") + ("%" if fmt.endswith("%}") else "")
            cells.append(text)
        lines.append(cells)
    if markdown:
        out = ["| " + " | ".join(heads) + " |", "|" + "|".join("---" for _ in heads) + "|"]
        out += ["| " + " | ".join(c) + " |" for c in lines]
        return "\n".join(out)
    widths = [max(len(h), *(len(c[i]) for c in lines)) for i, h in enumerate(heads)]
    fmt_line = lambda cs: "  ".join(c.rjust(w) for c, w in zip(cs, widths, strict=True))  # noqa: E731
    return "\n".join([fmt_line(heads), *(fmt_line(c) for c in lines)])


def compare(controllers: Sequence[str], scene: str = "peg-array", seeds: int = 10, robot: str = "acm-r5",
            particles: int | None = None, seconds: float | None = None, jobs: int = 1, out: str | Path | None = None,
            progress: bool = True, engine: str = "local", ablate: bool = False,
            settings: dict[str, Any] | None = None, policy: str | None = None,
            densities: str | None = None, params: dict[str, float] | None = None,
            sense_walls: bool = True) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """Run every controller on seeds ``0..seeds-1``; returns (runs, summary rows) and, with
    ``out``, writes ``runs.json``, ``summary.json`` and ``table.md`` there. Each finished run is
    kept in ``out/runs/`` as it completes, and a comparison started again resumes from them.

    With ``ablate``, every controller also runs each seed with the obstacles hidden from it
    (:class:`ObstaclesHidden`); its row then gains ``collisions_seen_over_hidden``, the ratio of its
    mean collisions seeing the obstacles to those with them hidden, with a 95 % bootstrap
    interval over the seeds (:func:`collision_ratio`), and ``table.md`` a second table of them.
    ``settings`` go to every filter controller (e.g. ``{"near": "predicted"}``); ``policy`` is the
    run folder of the ``policy`` controller (a policy trained by ``pgm-snake train``); ``densities``
    a learned density set for the Bayesian controllers (``"thesis"`` or a folder, :mod:`models.learned`);
    ``params`` density parameters for every filter controller (e.g. ``{"weight_r": 10}``; the
    baselines without a filter have none); ``sense_walls`` (the default) senses the scene's walls
    as obstacles too, for every controller (:attr:`RunSpec.sense_walls`)."""
    filters = ("bf", "pfc", "cenbc", "decbc", "disbc")
    settings = dict(settings or {})
    params = dict(params or {})

    def own_params(c: str) -> dict[str, float]:
        return dict(params) if c in filters else {}

    def own(c: str) -> dict[str, Any]:
        if c == "policy":
            return {"policy": str(policy)} if policy is not None else {}
        bayesian = c in ("cenbc", "decbc", "disbc")
        learned = {"densities": str(densities)} if densities is not None and bayesian else {}
        mine = {k: v for k, v in settings.items() if bayesian or k not in BAYESIAN_ONLY_SETTINGS}  # BF and PFC take none of these
        if bayesian:
            mine.pop("follow", None)  # the head filters' follow-the-leader prediction: theirs alone
        if c == "disbc":  # DisBC filters each link apart: no shared increment, no joint-state attraction point
            for k in JOINT_STATE_SETTINGS:
                mine.pop(k, None)
        return {**mine, **learned} if c in filters else {}

    for c in controllers:  # fail early on bad names, settings and parameters
        make_controller(c, particles=particles if c not in NO_PARTICLES else None, params=own_params(c) or None, **own(c))
    folder = check_output_folder(out) if out is not None else None
    hidden = (False, True) if ablate else (False,)
    specs = [RunSpec(c, scene, robot, seed, seconds, particles if c not in NO_PARTICLES else None, own_params(c), own(c),
                     hide_obstacles=h, sense_walls=sense_walls)
             for c in controllers for h in hidden for seed in range(seeds)]
    runs = run_many(specs, jobs=jobs, progress=progress, store=folder / "runs" if folder is not None else None, engine=engine)
    for spec, r in zip(specs, runs, strict=True):
        r["controller"] = spec.controller
        r["seed"] = spec.seed
        r["obstacles_hidden"] = spec.hide_obstacles
    seen = [r for r in runs if not r["obstacles_hidden"]]
    rows = summarise(seen)
    if ablate:
        for row in rows:
            c = row["controller"]
            a = {r["seed"]: r.get("unexpected_collisions") for r in seen if r["controller"] == c}
            b = {r["seed"]: r.get("unexpected_collisions") for r in runs if r["obstacles_hidden"] and r["controller"] == c}
            blind = summarise([r for r in runs if r["obstacles_hidden"] and r["controller"] == c])[0]
            row["obstacles_hidden"] = {m: blind[m] for m, _, _ in METRICS}
            row["collisions_seen_over_hidden"] = collision_ratio([a[k] for k in sorted(a)], [b[k] for k in sorted(a)])
    if folder is not None:
        write_text_atomic(folder / "runs.json", json.dumps(runs, indent=1))
        write_text_atomic(folder / "summary.json", json.dumps(rows, indent=1))
        with_params = "".join(f", `{k} = {v:g}`" for k, v in sorted(params.items()))
        walls = "" if sense_walls else ", the walls unsensed"
        header = f"{', '.join(controllers)} on {scene} with {robot}{with_params}{walls}, seeds 0..{seeds - 1} (mean ± 95 % CI)\n\n"
        text = header + format_table(rows) + "\n"
        if ablate:
            text += "\nThe obstacle ablation: each controller with the obstacles hidden from it (the physics keeps them)\n\n"
            text += format_ablation(rows) + "\n"
        write_text_atomic(folder / "table.md", text)
    return runs, rows


def collision_ratio(seen: Sequence[float | None], hidden: Sequence[float | None], draws: int = 4000,
                    seed: int = 0) -> dict[str, float]:
    """``mean(seen) / mean(hidden)`` collisions over paired seeds, with a 95 % percentile bootstrap
    interval (the seeds resampled together); ``nan`` where the hidden runs have no collision.

    >>> r = collision_ratio([1, 0, 1, 0], [2, 2, 2, 2])
    >>> r["ratio"], r["low"] <= r["ratio"] <= r["high"]
    (0.25, True)
    """
    pairs = np.array([(a, b) for a, b in zip(seen, hidden, strict=True) if a is not None and b is not None], dtype=float)
    if len(pairs) == 0 or pairs[:, 1].sum() == 0:
        return {"ratio": math.nan, "low": math.nan, "high": math.nan, "n": len(pairs)}
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(pairs), (draws, len(pairs)))
    num, den = pairs[idx, 0].sum(1), pairs[idx, 1].sum(1)
    boot = np.where(den > 0, num / np.where(den > 0, den, 1), np.nan)
    low, high = np.nanpercentile(boot, [2.5, 97.5])
    return {"ratio": float(pairs[:, 0].sum() / pairs[:, 1].sum()), "low": float(low), "high": float(high), "n": len(pairs)}


def format_ablation(rows: Sequence[dict[str, Any]]) -> str:
    """The ablation rows as a markdown table: collisions and success seeing / with the obstacles
    hidden, and the collision ratio with its interval."""
    out = ["| controller | collisions seen | collisions hidden | seen / hidden (95 % CI) | success seen | success hidden |",
           "|---|---|---|---|---|---|"]
    for row in rows:
        if "collisions_seen_over_hidden" not in row:
            continue
        r, h = row["collisions_seen_over_hidden"], row["obstacles_hidden"]
        ratio = "-" if math.isnan(r["ratio"]) else f"{r['ratio']:.2f} ({r['low']:.2f}-{r['high']:.2f})"
        out.append(f"| {row['controller']} | {row['unexpected_collisions']['mean']:.1f} | {h['unexpected_collisions']['mean']:.1f} "
                   f"| {ratio} | {row['success']['mean']:.0%} | {h['success']['mean']:.0%} |")
    return "\n".join(out)


def default_jobs() -> int:
    return max(1, min(4, (os.cpu_count() or 1)))
