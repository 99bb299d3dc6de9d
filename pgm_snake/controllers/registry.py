"""Controllers by name, with the thesis's sample sizes as defaults.

>>> sorted(CONTROLLERS)
['bf', 'cenbc', 'decbc', 'disbc', 'pfc', 'policy', 'scc', 'serpenoid']
>>> make_controller("decbc", particles=100).settings.particles
100
>>> make_controller("bff")
Traceback (most recent call last):
...
pgm_snake.controllers.base.ControllerError: unknown controller 'bff'; choose one of serpenoid, scc, bf, pfc, cenbc, decbc, disbc, policy (did you mean 'bf'?)
"""

from __future__ import annotations

import difflib
from typing import Any

from inference.base import positive_int
from pgm_snake.controllers.base import ControllerError, GaitController, GaitSettings
from pgm_snake.controllers.baselines import HeadFilterController, SCCSettings, ShapeCompliantController
from pgm_snake.controllers.bayesian import BayesianController, BayesianSettings

__all__ = ["CONTROLLERS", "DEFAULT_PARTICLES", "FUSED", "NO_PARTICLES", "make_controller"]

#: what each controller is, for --help and tables
CONTROLLERS: dict[str, str] = {
    "serpenoid": "open-loop serpenoid gait (1.11)",
    "scc": "shape-based compliant control, admittance on the joint torques (3.1)",
    "bf": "Bayes filter on the head link, the body following (Sec. 4.3.1)",
    "pfc": "particle-filter controller on the head with obstacle avoidance (Sec. 4.3.1)",
    "cenbc": "centralized Bayesian controller, SIS over the joint state (ch. 3)",
    "decbc": "decoupled Bayesian controller, MNSF grouping (ch. 4)",
    "disbc": "distributed Bayesian controller, per-link message passing (ch. 5)",
    "policy": "a policy trained by pgm-snake train (CCRL or MFRL), uncoached: policy=RUN_FOLDER",
}

#: the controllers without particles
NO_PARTICLES = ("serpenoid", "scc", "policy")

#: the sample sizes of Table 4.2 (BF 2000, PFC 1000, CenBC and DecBC 300) and Table 5.1 (DisBC 90)
DEFAULT_PARTICLES: dict[str, int] = {"bf": 2000, "pfc": 1000, "cenbc": 300, "decbc": 300, "disbc": 90}


#: the controllers whose filter has a fused step (inference.compile_filter(fused=...))
FUSED = ("cenbc", "decbc")


def make_controller(name: str, particles: int | None = None, seed: int = 0, params: dict[str, Any] | None = None,
                    gait: GaitSettings | None = None, **settings: Any) -> GaitController:
    """A controller by name; ``particles`` defaults to the thesis's sample size for it, ``params``
    overrides density parameters, other keywords go to its settings (e.g. ``update_period``)."""
    if name not in CONTROLLERS:
        close = difflib.get_close_matches(name, CONTROLLERS, n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise ControllerError(f"unknown controller {name!r}; choose one of {', '.join(CONTROLLERS)}{hint}")
    if particles is not None:
        try:
            positive_int("particles", particles)
        except ValueError as err:
            raise ControllerError(str(err)) from None
    if "fused" in settings and name not in FUSED:
        raise ControllerError(f"{name} has no fused step (fused=, --fused): only {' and '.join(FUSED)} have one")
    if name in NO_PARTICLES:
        if particles is not None:
            raise ControllerError(f"{name} has no particles; drop --particles")
        if name == "policy":
            path = settings.pop("policy", None)
            if path is None or settings or params:
                raise ControllerError("policy needs policy=RUN_FOLDER (--policy) and takes nothing else")
            from pgm_snake.controllers.policy import PolicyController

            return PolicyController(path)
        if "policy" in settings:
            raise ControllerError(f"policy= is for the policy controller, not {name}")
        if name == "serpenoid":
            if settings or params:
                raise ControllerError(f"serpenoid takes no settings, got {', '.join([*settings, *(params or {})])}")
            return GaitController(gait)
        try:
            return ShapeCompliantController(SCCSettings(**settings), gait)
        except TypeError as err:
            raise ControllerError(f"scc: {err}") from None
    n = particles or DEFAULT_PARTICLES[name]
    if name in ("bf", "pfc"):
        try:
            return HeadFilterController(name, particles=n, avoid_obstacles=name == "pfc", params=params, gait=gait, seed=seed, **settings)
        except TypeError as err:
            raise ControllerError(f"{name}: {err}") from None
    try:
        s = BayesianSettings(particles=n, seed=seed, params=dict(params or {}), **settings)
    except TypeError as err:
        raise ControllerError(f"{name}: {err}") from None
    return BayesianController(name, s, gait)
