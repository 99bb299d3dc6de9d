"""The Bayesian controllers: CenBC (ch. 3), DecBC (ch. 4), DisBC (ch. 5), each a compiled filter
driving the serpenoid gait.

Every ``update_period`` seconds the controller turns the observation into the filter's inputs
(the observed shape ``Q_t`` fitted from recent joint angles, :mod:`pgm_snake.controllers.shape`,
and the surroundings ``O_t``: target, obstacles, the current link poses), steps the filter, and
takes its prediction of ``X_{t+1}`` (amplitude, offset per joint) as the gait's shape. Between
updates the gait runs with the last shape. The shape parameters change on the time scale of a
gait period (2 s at the default omega), so updating at 10 Hz (``update_period``) loses little
that the 10 ms control step would catch, and leaves the control step its time.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from inference import compile_filter
from inference.base import Prior, Surroundings, positive_int
from inference.distributed import OBSTACLE_PREDICTIONS, PREDICTORS
from models.densities import (
    ATTRACTION_POINTS,
    NEAR_MODES,
    OBJECT_COMBINES,
    PROPAGATION_RATIOS,
    STIMULUS_LINKS,
    RandomWalk,
    ReflectedRandomWalk,
    check_density_params,
    default_density_params,
)
from models.kinematics import ANCHORS, SnakeGeometry
from models.learned import MNSF_KINDS
from models.zoo import SNAKE_DYNAMICS, controller_model
from pgm_snake.controllers.base import ControllerError, GaitController, GaitSettings
from pgm_snake.controllers.shape import ShapeFitter
from pgm_snake.gait_calibration import MEASURED_GAINS
from robots.protocol import Observation, Robot

__all__ = ["LENGTH_PARAMS", "scaled_params", "geometry_for", "robot_preset_name", "GAINS", "gait_box",
           "DEFAULT_PARAMS", "CONTROLLER_PARAMS", "BayesianSettings", "BayesianController", "surroundings_from",
           "BAYESIAN", "gait_dynamics", "INTERACTION_DEFAULTS", "CONTROLLER_DEFAULTS", "interaction_defaults",
           "PLAIN_SETTINGS", "MNSF_SETTINGS", "BAYESIAN_ONLY_SETTINGS",
           "CLEARANCES", "link_clearance"]

# controller name -> backend (the model is models.zoo.controller_model(name, n_joints))
BAYESIAN = {"cenbc": "sis", "decbc": "decoupled", "disbc": "distributed"}


#: density parameters the controllers use unless told otherwise (see inference.compile_filter):
#: target attraction sigma_a (m), Gaussian observation sigma_o (rad), obstacle repulsion
#: sigma_r (m) and alpha_r, the radius (m) within which an obstacle counts as near a link,
#: and the couplings sigma_c (rad) of the MNSF (4.15) and of DisBC's inter-link likelihood (5.9).
#: Shared by every controller (a controller's own are CONTROLLER_PARAMS); first set by a 3-seed
#: sweep on peg-array, then re-examined on the training scenes (docs/design.md, "How the shared
#: parameters were chosen"); the lengths are for the ACM-R5 (0.201 m links) and scale with another robot's link length
#: (:func:`scaled_params`). The values are the densities' defaults (:mod:`models.densities`,
#: their one home), read from there.
DEFAULT_PARAMS: dict[str, float] = {k: v for k, v in default_density_params().items() if k != "reach"}


@dataclass(frozen=True)
class BayesianSettings:
    """The filter's size and densities; ``params`` overrides the density parameters of
    :func:`inference.compile_filter` (``sigma_a``, ``sigma_r``, ``alpha_r``, ``sigma_m``, ...).

    ``near``, ``reflect``, ``anchor``, ``sweep``, ``stimulus_link``, ``propagation_ratio``, ``object_combine`` and
    ``clearance`` left as None take the controller's defaults: the interaction settings of issue 12
    (:data:`INTERACTION_DEFAULTS`: the near set from the predicted links, the particles kept in the
    gait's range, the kinematic model anchored at the body's centroid, the obstacles scored at
    ``sweep`` instants over the horizon, DecBC's MNSF with the kernel form of its propagation ratio
    and its group's objects' factors multiplied (``object_combine="product"``,
    ``bench/object_combine.py``), the gaps from the links' centres (``clearance``,
    :func:`link_clearance`); chosen on the training scene ``train-pegs``; CenBC's ``sweep`` and
    DecBC's ``sweep`` and ``stimulus_link`` are their own, :data:`CONTROLLER_DEFAULTS`), except
    where the step has no form for them, the fused steps and the coach's modulated dynamics, which
    take :data:`PLAIN_SETTINGS` (and learned MNSF terms, which give their own ratio: ``"density"``)."""

    particles: int = 300
    rounds: int = 3
    update_period: float = 0.1  # s
    dynamics_sigma: tuple[float, ...] = SNAKE_DYNAMICS.sigma  # random walk per step (rad): amplitude, offset
    prior_std: tuple[float, float] = (0.05, 0.05)
    measurement: str = "gaussian"
    params: dict[str, Any] = field(default_factory=dict)
    horizon: float = 1.0  # s: how far ahead the kinematic model predicts the links
    seed: int = 0
    fused: bool | str = False  # CenBC and DecBC: the fused step (inference.compile_filter(fused=...))
    near: str | None = None  # where the obstacles near a link are looked for: "current" links or "predicted" ones (Sec. 3.2.1)
    reflect: bool | None = None  # keep the particles inside the gait's range (a reflected random walk, issue 12)
    stimulus_link: str | None = None  # DecBC: the MNSF's stimulus on a group's first link or each particle's nearest (Fig. 4.5)
    object_combine: str | None = None  # DecBC: the MNSF sums over a group's objects (4.13) or multiplies their factors (OBJECT_COMBINES)
    propagation_ratio: str | None = None  # DecBC: the MNSF's propagation ratio (4.15), "density" (normalised Gaussians) or "kernel"
    obstacle_prediction: str | None = None  # DisBC: a link's obstacles on its own "local" prediction or its place in the "body"
    target_prediction: str = "body"  # DisBC: the head its target term attracts, head-anchored or placed by the anchor (PREDICTORS)
    anchor: str | None = None  # the kinematic model moves the head or the body's centroid (models.kinematics.SnakeGeometry)
    sweep: int | None = None  # instants over the horizon at which the obstacle factors score the body (models.kinematics.swept)
    gains: str = "nominal"  # the kinematic model's speed and turn gains: "nominal" or "measured" (GAINS)
    shared_amplitude: bool = False  # CenBC, DecBC: one amplitude increment per particle for every joint (gait_dynamics)
    attraction_point: str = "head"  # CenBC, DecBC: the target attraction on the predicted head or centroid (ATTRACTION_POINTS)
    densities: str | None = None  # learned densities (models.learned): "thesis", "thesis-image", "thesis-stimulus" or a folder
    clearance: str | None = None  # the obstacles' gaps from the links' centres or their surface (CLEARANCES, link_clearance)

    def resolved(self, defaults: dict[str, Any]) -> BayesianSettings:
        """These settings with ``near``, ``reflect``, ``anchor``, ``sweep``, ``propagation_ratio`` and ``obstacle_prediction``
        that are None taken from ``defaults``."""
        return dataclasses.replace(self, **{k: v for k, v in defaults.items() if getattr(self, k) is None})

    def __post_init__(self) -> None:
        try:
            positive_int("particles", self.particles)
            check_density_params(self.params)
        except ValueError as err:
            raise ControllerError(str(err)) from None
        if not (self.update_period > 0 and math.isfinite(self.update_period)):
            raise ControllerError(f"update_period must be a positive number of seconds, got {self.update_period!r}")
        if self.fused not in (False, True, "native", "compiled", "eager"):
            raise ControllerError(f"fused must be False, True, 'native', 'compiled' or 'eager', got {self.fused!r}")
        if self.near is not None and self.near not in NEAR_MODES:
            raise ControllerError(f"near must be one of {', '.join(NEAR_MODES)}, got {self.near!r}")
        if self.reflect is not None and not isinstance(self.reflect, bool):
            raise ControllerError(f"reflect must be True or False, got {self.reflect!r}")
        if self.anchor is not None and self.anchor not in ANCHORS:
            raise ControllerError(f"anchor must be one of {', '.join(ANCHORS)}, got {self.anchor!r}")
        if self.gains not in GAINS:
            raise ControllerError(f"gains must be one of {', '.join(GAINS)}, got {self.gains!r}")
        if self.attraction_point not in ATTRACTION_POINTS:
            raise ControllerError(f"attraction_point must be one of {', '.join(ATTRACTION_POINTS)}, got {self.attraction_point!r}")
        if not isinstance(self.shared_amplitude, bool):
            raise ControllerError(f"shared_amplitude must be True or False, got {self.shared_amplitude!r}")
        if self.sweep is not None and (isinstance(self.sweep, bool) or not isinstance(self.sweep, int) or self.sweep < 1):
            raise ControllerError(f"sweep must be a whole number of instants, at least 1, got {self.sweep!r}")
        if self.object_combine is not None and self.object_combine not in OBJECT_COMBINES:
            raise ControllerError(f"object_combine must be one of {', '.join(OBJECT_COMBINES)}, got {self.object_combine!r}")
        if self.stimulus_link is not None and self.stimulus_link not in STIMULUS_LINKS:
            raise ControllerError(f"stimulus_link must be one of {', '.join(STIMULUS_LINKS)}, got {self.stimulus_link!r}")
        if self.obstacle_prediction is not None and self.obstacle_prediction not in OBSTACLE_PREDICTIONS:
            raise ControllerError(f"obstacle_prediction must be one of {', '.join(OBSTACLE_PREDICTIONS)}, "
                                  f"got {self.obstacle_prediction!r}")
        if self.target_prediction not in PREDICTORS:
            raise ControllerError(f"target_prediction must be one of {', '.join(PREDICTORS)}, got {self.target_prediction!r}")
        if self.propagation_ratio is not None and self.propagation_ratio not in PROPAGATION_RATIOS:
            raise ControllerError(f"propagation_ratio must be one of {', '.join(PROPAGATION_RATIOS)}, got {self.propagation_ratio!r}")
        if self.clearance is not None and self.clearance not in CLEARANCES:
            raise ControllerError(f"clearance must be one of {', '.join(CLEARANCES)}, got {self.clearance!r}")
        if self.densities is not None and not isinstance(self.densities, str):
            raise ControllerError(f"densities names a learned density set ('thesis', 'thesis-image' or a folder), got {self.densities!r}")


#: the controllers' interaction settings (issue 12): chosen on the training scene train-pegs, where
#: against PLAIN_SETTINGS they raised or kept every controller's success and lowered its collisions
#: (docs/results/interaction-defaults.md); DecBC's propagation ratio by the rule of
#: bench/mnsf_propagation.py (docs/results/mnsf-propagation.md)
INTERACTION_DEFAULTS: dict[str, Any] = {"near": "predicted", "reflect": True, "anchor": "centroid", "sweep": 1,
                                        "stimulus_link": "first", "propagation_ratio": "kernel", "obstacle_prediction": "local",
                                        "object_combine": "product", "clearance": "centre"}
#: a controller's own interaction defaults, over INTERACTION_DEFAULTS: CenBC scores its obstacle
#: factors at 4 instants over the horizon (bench/swept_shared.py: on both training scenes it lowered
#: CenBC's collisions and ratio; peg-array 0.48, random 0.28, with the walls sensed in every run,
#: which the corridor needs; docs/results/swept-alone.md, swept-corridor-walls.md); DecBC scores its
#: MNSF's object-link stimulus on each particle's link nearest the object (Fig. 4.5) at 4 instants
#: (bench/decbc_nearest_swept.py: on fresh seeds of both training scenes it lowered DecBC's collisions
#: and ratio, kept the corridor and 11.2x real time; peg-array 0.47, random 0.49;
#: docs/results/decbc-nearest-swept-step7.md, decbc-nearest-swept-reporting.md)
CONTROLLER_DEFAULTS: dict[str, dict[str, Any]] = {"cenbc": {"sweep": 4}, "decbc": {"stimulus_link": "nearest", "sweep": 4}}


#: a controller's own density parameters, over DEFAULT_PARAMS (a parameter the user gives wins): PFC's
#: head repulsion brought level with its target term, the attraction 0.5 m wide and the repulsion
#: tempered by 10 (bench/pfc_balance.py: on both training scenes it lowered PFC's collisions and ratio,
#: kept the corridor, and on the reporting scenes PFC collides 2.2 times per run on peg-array
#: against 4.7 and 0.3 on random against 1.0; docs/results/pfc-balance.md)
CONTROLLER_PARAMS: dict[str, dict[str, float]] = {"pfc": {"sigma_a": 0.5, "weight_r": 10.0}}


def interaction_defaults(name: str) -> dict[str, Any]:
    """The interaction settings controller ``name`` takes where its settings leave them None:
    :data:`INTERACTION_DEFAULTS` with its own (:data:`CONTROLLER_DEFAULTS`) over them."""
    return {**INTERACTION_DEFAULTS, **CONTROLLER_DEFAULTS.get(name, {})}


#: the settings of the steps that have no form for INTERACTION_DEFAULTS' reflection, anchor and
#: kernel ratio (the fused steps), and the coach's default (the coach RL experiments were measured
#: with them; ``TrainConfig(coach_settings="defaults")`` gives the coach INTERACTION_DEFAULTS)
PLAIN_SETTINGS: dict[str, Any] = {"near": "current", "reflect": False, "anchor": "head", "sweep": 1, "stimulus_link": "first",
                                  "propagation_ratio": "density", "obstacle_prediction": "local", "object_combine": "sum",
                                  "clearance": "centre"}


#: the settings of DecBC's MNSF alone (the other controllers have none)
MNSF_SETTINGS = ("stimulus_link", "propagation_ratio", "object_combine")
#: the settings the per-joint Bayesian controllers take and the head filters (BF, PFC) do not
BAYESIAN_ONLY_SETTINGS = (*MNSF_SETTINGS, "obstacle_prediction", "target_prediction", "shared_amplitude", "attraction_point")
#: the settings of the joint-state steps (CenBC, DecBC) that DisBC, filtering each link apart, has no form for
JOINT_STATE_SETTINGS = ("shared_amplitude", "attraction_point")


#: the parameters in DEFAULT_PARAMS that are the robot's lengths (m), chosen for the ACM-R5's 0.201 m
#: links: the obstacle factor's width and the near radius. The target attraction's lengths
#: (``sigma_a``, ``reach_a``) are the scene's (its target is 0.25 m across for either robot) and
#: are not scaled: scaled to the JAW-I's links, (3.13) was seven times as steep and outweighed its
#: obstacle terms (``bench/target_scale.py``, ``docs/results/target-scale.md``)
LENGTH_PARAMS = ("sigma_r", "radius")


def scaled_params(geometry: SnakeGeometry) -> dict[str, float]:
    """DEFAULT_PARAMS with the robot's lengths (:data:`LENGTH_PARAMS`) scaled by its link length
    over the ACM-R5's, so that a smaller snake (JAW-I: 0.075 m links) sees obstacles in body lengths;
    the target attraction's width stays the scene's."""
    k = geometry.link_length / SnakeGeometry(n_joints=geometry.n_joints).link_length
    return {name: v * k if name in LENGTH_PARAMS else v for name, v in DEFAULT_PARAMS.items()}


#: the kinematic model's speed and turn gains a controller can take (its ``gains`` setting):
#: ``"nominal"``, ``SnakeGeometry``'s defaults (the speed proportional to the amplitude, right at
#: A = 0.6), or ``"measured"``, those of ``pgm_snake.gait_calibration.MEASURED_GAINS`` for the
#: robot's preset (docs/results/gait-calibration.md, speed-model-closed-loop.md)
GAINS = ("nominal", "measured")


def robot_preset_name(robot: Robot) -> str | None:
    """The preset a robot is (``"acm-r5"``, ``"jaw-i"``), where it says: a simulation's
    ``robot.robot.name`` or the hardware's ``preset_name``."""
    return getattr(robot, "preset_name", None) or getattr(getattr(robot, "robot", None), "name", None)


#: where the obstacle factors measure a gap from (a controller's ``clearance`` setting): ``"centre"``,
#: each predicted link's centre (the thesis's point links), or ``"surface"``, its surface, the link
#: taken as a disc of the robot's capsule radius about its centre (:func:`link_clearance`)
CLEARANCES = ("centre", "surface")


def link_clearance(robot: Robot, clearance: str) -> float:
    """How much the obstacles a controller's filter sees are grown (m): 0 for ``"centre"``, the
    robot's capsule radius (half its links' narrower side) for ``"surface"``, so that every gap the
    obstacle factors score, (3.14), (4.15), (5.20), runs from the link's surface, and a link touching
    an obstacle sideways is at gap 0, where (3.14) is at its floor. The radius comes from a
    simulation's preset (``robot.robot``) or, for the hardware, the preset it names; a robot that
    gives neither is refused.

    >>> from robots.sim.presets import make_robot
    >>> class Sim:
    ...     robot = make_robot("acm-r5")
    >>> link_clearance(Sim(), "surface"), link_clearance(Sim(), "centre")
    (0.062, 0.0)
    """
    if clearance not in CLEARANCES:
        raise ControllerError(f"clearance must be one of {', '.join(CLEARANCES)}, got {clearance!r}")
    if clearance == "centre":
        return 0.0
    from robots.sim.presets import PRESETS

    preset = getattr(robot, "robot", None)
    if getattr(preset, "capsule_radius", None) is None:
        preset = PRESETS.get(robot_preset_name(robot) or "")
    if preset is None:
        raise ControllerError(f"clearance='surface' needs the robot's link width; {type(robot).__name__} names no preset "
                              f"(presets: {', '.join(PRESETS)})")
    return float(preset.capsule_radius)


def geometry_for(robot: Robot, gait: GaitSettings, horizon: float, anchor: str = "head", gains: str = "nominal",
                 sweep: int = 1) -> SnakeGeometry:
    """The kinematic model for ``robot``: its link length (``robot.link_length`` or, for the
    simulation, ``robot.robot.link_length``), the gait's frequency and phase lag, and the speed
    and turn gains (:data:`GAINS`): ``"nominal"``, the ACM-R5's nominal forward speed per radian
    of amplitude scaled by the link length (turn rate per radian of offset kept), or
    ``"measured"``, the gains measured for the robot's preset
    (:data:`pgm_snake.gait_calibration.MEASURED_GAINS`; a robot of another preset is refused).
    ``anchor``: the point the model moves, ``sweep``: the instants at which the obstacle factors
    score the body (:class:`models.kinematics.SnakeGeometry`)."""
    if gains not in GAINS:
        raise ControllerError(f"gains must be one of {', '.join(GAINS)}, got {gains!r}")
    link = getattr(robot, "link_length", None) or getattr(getattr(robot, "robot", None), "link_length", None)
    base = SnakeGeometry(n_joints=robot.n_joints)
    link = float(link) if link else base.link_length
    if gains == "measured":
        name = robot_preset_name(robot)
        chosen = MEASURED_GAINS.get(name or "")
        if chosen is None:
            raise ControllerError(f"gains='measured': no gains were measured for robot {name or type(robot).__name__!r} "
                                  f"(measured: {', '.join(MEASURED_GAINS)}; bench/gait_calibration.py measures a preset)")
    else:
        chosen = {"speed_gain": base.speed_gain * link / base.link_length, "speed_offset": 0.0, "turn_gain": base.turn_gain}
    return SnakeGeometry(n_joints=robot.n_joints, link_length=link, omega=gait.omega, beta=gait.beta, horizon=horizon,
                         anchor=anchor, sweep=sweep, **chosen)


def gait_box(gait: GaitSettings) -> tuple[tuple[float, float], tuple[float, float]]:
    """The range the gait commands, ``((min_amplitude, -max_offset), (max_amplitude, max_offset))``
    (rad): the box the reflected walks keep the particles in."""
    return (gait.min_amplitude, -gait.max_offset), (gait.max_amplitude, gait.max_offset)


def gait_dynamics(sigma: tuple[float, ...], gait: GaitSettings, reflect: bool,
                  shared_amplitude: bool = False) -> RandomWalk | ReflectedRandomWalk:
    """The shape state's random walk; with ``reflect`` kept inside the range the gait commands
    (amplitude ``[min_amplitude, max_amplitude]``, offset ``[-max_offset, max_offset]``); with
    ``shared_amplitude`` the amplitude's increment is one draw per particle for every joint
    (:class:`models.densities.ReflectedRandomWalk`'s ``shared``), the offsets' stay per joint."""
    if not reflect:
        if shared_amplitude:
            raise ControllerError("shared_amplitude is a form of the reflected walk: give reflect=True (the default)")
        return RandomWalk(tuple(sigma))
    return ReflectedRandomWalk(tuple(sigma), *gait_box(gait), shared=(0,) if shared_amplitude else ())


def surroundings_from(obs: Observation, clearance: float = 0.0) -> Surroundings:
    """The filter's view of an observation: link poses, the gait clock, the first target, the
    obstacles, each grown by ``clearance`` (m; :func:`link_clearance`)."""
    poses = torch.as_tensor(obs.link_poses, dtype=torch.float32)
    targets = obs.targets
    obstacles = obs.obstacles
    return Surroundings(
        link_xy=poses[:, :2], link_yaw=poses[:, 2], time=float(obs.time),
        target=torch.as_tensor(targets[0].position, dtype=torch.float32) if targets else None,
        obstacles=torch.as_tensor(np.array([o.position for o in obstacles]).reshape(-1, 2), dtype=torch.float32),
        radii=torch.as_tensor([o.radius + clearance for o in obstacles], dtype=torch.float32),
    )


class BayesianController(GaitController):
    """A compiled filter (``backend`` over thesis model ``model``) steering the serpenoid gait."""

    def __init__(self, name: str, settings: BayesianSettings | None = None, gait: GaitSettings | None = None,
                 geometry: SnakeGeometry | None = None, device: str = "cpu"):
        if name not in BAYESIAN:
            raise ControllerError(f"unknown Bayesian controller {name!r}; choose one of {', '.join(BAYESIAN)}")
        super().__init__(gait)
        self.name = name
        self.backend = BAYESIAN[name]
        settings = settings or BayesianSettings()
        if settings.fused is not False:
            if (settings.reflect or settings.anchor == "centroid" or settings.sweep not in (None, 1)
                    or settings.propagation_ratio == "kernel" or settings.object_combine == "product"):
                raise ControllerError(f"{name}: the fused step has no reflected walk, no centroid anchor, no sweep, no kernel "
                                      f"propagation ratio and no product over a group's objects; give reflect=False, "
                                      f"anchor='head', sweep=1, propagation_ratio='density' and object_combine='sum' (or leave "
                                      f"them to default) with fused")
            settings = settings.resolved(PLAIN_SETTINGS)
        self.settings = settings.resolved(interaction_defaults(name))
        joint_only = [f"{k}={getattr(self.settings, k)!r}" for k in JOINT_STATE_SETTINGS
                      if getattr(self.settings, k) != getattr(BayesianSettings, k)]
        if joint_only and (self.backend == "distributed" or self.settings.fused is not False):
            raise ControllerError(f"{name}: {', '.join(joint_only)} needs the joint state's generic step (cenbc, decbc, not "
                                  f"fused); DisBC filters each link apart")
        if self.settings.shared_amplitude and not self.settings.reflect:
            raise ControllerError(f"{name}: shared_amplitude is a form of the reflected walk: give reflect=True (the default)")
        if self.settings.fused is not False and self.backend == "distributed":
            raise ControllerError(f"{name}: the fused step exists for cenbc and decbc, not for the distributed backend")
        self._geometry = geometry
        self.device = device
        self.filter = None
        self.estimates: list[tuple[float, torch.Tensor, torch.Tensor]] = []  # (time, particles, log-weights), kept when record=True
        self.record = False
        self.learned = self._load_learned()
        if self.learned and self.settings.clearance != "centre":
            raise ControllerError(f"{name}: clearance={self.settings.clearance!r} grows the obstacles the filter sees; the learned "
                                  f"densities were fitted on gaps from the links' centres: give clearance='centre' with densities")
        if settings.propagation_ratio is None and any(k in MNSF_KINDS for k in self.learned or {}):
            self.settings = dataclasses.replace(self.settings, propagation_ratio="density")  # the learned pair's own ratio

    def _load_learned(self) -> dict[str, Any] | None:
        """The learned density set of ``settings.densities`` (None without one); a bad name is a ControllerError."""
        if self.settings.densities is None:
            return None
        from models.learned import DensityFileError
        from pgm_snake.learned_densities import load_density_set

        try:
            return load_density_set(self.settings.densities)
        except DensityFileError as err:
            raise ControllerError(str(err)) from None

    def _model_and_measurement(self, model: Any) -> tuple[Any, str | None]:
        """``model`` with the learned densities attached, and the measurement to compile with
        (none where a learned observation replaces it)."""
        if not self.learned:
            return model, self.settings.measurement
        from models.learned import DensityFileError
        from pgm_snake.learned_densities import attach_learned

        try:
            model, done = attach_learned(model, self.learned)
        except DensityFileError as err:
            raise ControllerError(f"{self.name}: {err}") from None
        self.attached = [k for k, d in self.learned.items() if any(line.endswith(f"learned {d.name}") for line in done)]
        replaced = "observation" in self.attached or "image-observation" in self.attached
        return model, None if replaced else self.settings.measurement

    @property
    def sensor_images(self) -> tuple[str, ...]:
        """The sensor images this controller reads (its image observation model's; () without one):
        the simulation must be made with them (``SensorConfig(images=...)``)."""
        d = (self.learned or {}).get("image-observation")
        return (str(d.manifest.get("image", "lidar")),) if d is not None else ()

    def _observation(self, observation: Observation) -> torch.Tensor | None:
        """What the filter observes: the image for an image observation model, else the shape fitted
        from the joint angles (None before the first fit)."""
        if self.sensor_images:
            name = self.sensor_images[0]
            image = observation.images.get(name)
            if image is None:
                raise ControllerError(f"{self.name}: the image observation model reads the {name} images and the robot gives "
                                      f"none (make the simulation with SensorConfig(images=({name!r},)))")
            return torch.as_tensor(np.asarray(image), dtype=torch.float32)
        q = self.fitter.shape()
        return None if q is None else torch.as_tensor(q, dtype=torch.float32)

    def learned_out_of_range(self) -> dict[str, float]:
        """Per learned density, the share of its evaluations that fell outside its training range."""
        return {k: self.learned[k].out_of_range_fraction() for k in getattr(self, "attached", [])}

    def density_params(self, geometry: SnakeGeometry | None = None) -> dict[str, float]:
        """The density parameters this controller compiles with: the defaults, their lengths
        scaled to ``geometry``'s robot (:func:`scaled_params`), then the user's."""
        own = CONTROLLER_PARAMS.get(self.name, {})
        if geometry is None:
            return getattr(self, "_params", None) or {**DEFAULT_PARAMS, **own, **self.settings.params}
        return {**scaled_params(geometry), **own, **self.settings.params}

    def geometry_for(self, robot: Robot) -> SnakeGeometry:
        if self._geometry is not None:
            if self._geometry.n_joints != robot.n_joints:
                raise ControllerError(f"geometry has {self._geometry.n_joints} joints, the robot {robot.n_joints}")
            return self._geometry
        return geometry_for(robot, self.gait, self.settings.horizon, self.settings.anchor, self.settings.gains, self.settings.sweep)

    def reset(self, robot: Robot, observation: Observation) -> None:
        super().reset(robot, observation)
        s = self.settings
        geometry = self.geometry_for(robot)
        self.filter_geometry = geometry  # the kinematic model the filter predicts the links with
        self.clearance = link_clearance(robot, s.clearance)  # how much the obstacles the filter sees are grown (m)
        if self.filter is None or getattr(self.filter, "geometry", None) != geometry:
            self.close()
            self.filter = self._compile(robot, geometry)
            self._params = self.density_params(geometry)
        self.filter.record_factors = True  # each update's factor spreads (the generic step records them)
        self.factor_spreads: list[tuple[float, dict[str, float]]] = []
        L = robot.n_joints
        prior = Prior(torch.as_tensor(self.shape, dtype=torch.float32),
                      torch.as_tensor(np.tile(s.prior_std, (L, 1)), dtype=torch.float32))
        self.filter.init(prior)
        self.fitter = ShapeFitter(L, omega=self.gait.omega)
        self.fitter.add(observation.time, observation.joint_angles)
        self._next_update = observation.time
        self.estimates = []
        self.last_estimate = None
        self.updates = 0

    def _compile(self, robot: Robot, geometry: SnakeGeometry):
        """The filter this controller runs (its model at the robot's size, the gait's dynamics)."""
        s = self.settings
        model, measurement = self._model_and_measurement(controller_model(self.name, robot.n_joints))
        return compile_filter(model, backend=self.backend, particles=s.particles, rounds=s.rounds,
                              seed=s.seed, geometry=geometry, dynamics=gait_dynamics(s.dynamics_sigma, self.gait, s.reflect,
                                                                                    s.shared_amplitude),
                              measurement=measurement, params=self.density_params(geometry), device=self.device,
                              fused=s.fused, near=s.near, stimulus_link=s.stimulus_link,
                              **({"object_combine": s.object_combine} if s.object_combine not in (None, "sum") else {}),
                              **({"attraction_point": s.attraction_point} if s.attraction_point != "head" else {}),
                              propagation_ratio=s.propagation_ratio,
                              **({"obstacle_prediction": s.obstacle_prediction} if self.backend == "distributed" else {}),
                              **({"target_prediction": s.target_prediction} if self.backend == "distributed" else {}))

    def _filter_step(self, q: torch.Tensor | None, objects: Any):
        """One filter update (a subclass adds what else the step takes, e.g. the coach's action)."""
        return self.filter.step(q, objects)

    def update(self, observation: Observation) -> None:
        self.fitter.add(observation.time, observation.joint_angles)
        if observation.time + 1e-9 < self._next_update:
            return
        self._next_update += self.settings.update_period
        est = self._filter_step(self._observation(observation), surroundings_from(observation, self.clearance))
        self.last_estimate = est
        self.updates += 1
        if "factor_spread" in est.info:
            self.factor_spreads.append((observation.time, est.info["factor_spread"]))
        if self.record:
            self.estimates.append((observation.time, est.particles.detach().cpu().clone(), est.log_weights.detach().cpu().clone()))
        self.shape = est.state.detach().cpu().numpy().astype(float)

    def close(self) -> None:
        f, self.filter = self.filter, None
        if f is not None and hasattr(f, "close"):
            f.close()
