"""The models the controllers compile, sized for a robot.

The thesis's figures draw small examples (three links; Section 4.2's six links and five
objects). A controller needs the same structure at the robot's size with the objects of each
step, so:

- ``cenbc``: Fig. 3.1 as drawn (a joint state ``X`` over all joints; ``O`` an input);
- ``decbc``: Fig. 4.2a, the clustered DecBC graph, declared as a template (the links and the
  objects of a step clustered into ``X`` and ``O``; which objects touch which links changes each
  step, and the decoupled backend groups them at run time, Section 4.2);
- ``disbc``: Fig. 5.1 with its plate of links resized to the robot's joints.

Each carries the snake densities (:func:`models.zoo.snake.attach_snake_densities`) with the
Gaussian observation of Section 5.2.3, which every controller runs.

>>> m = controller_model("disbc", n_joints=8)
>>> m.plates
{'l': 8}
>>> controller_model("decbc", 8).check("O[t+1] _||_ O[0:t] | X[t+1], X[t]").holds  # (4.9)
True
"""

from __future__ import annotations

from models.dbn import DBN
from models.densities import GaussianObservation, HeadInput, ModulatedRandomWalk, RandomWalk, ReflectedRandomWalk
from models.errors import ModelSpecError
from models.zoo.snake import SNAKE_DYNAMICS, attach_snake_densities
from models.zoo.thesis import thesis_model

__all__ = ["CONTROLLER_MODELS", "controller_model", "head_filter_model", "coach_model", "link_coach_model"]

CONTROLLER_MODELS = ("cenbc", "decbc", "disbc")


def controller_model(name: str, n_joints: int) -> DBN:
    """The DBN template that controller ``name`` compiles, for a robot with ``n_joints`` joints."""
    if name not in CONTROLLER_MODELS:
        raise ModelSpecError(f"unknown controller model {name!r}; known: {', '.join(CONTROLLER_MODELS)}")
    if not (isinstance(n_joints, int) and n_joints >= 2):
        raise ModelSpecError(f"n_joints must be an integer >= 2, got {n_joints!r}")
    if name == "cenbc":  # every controller runs the Gaussian observation of Section 5.2.3
        return attach_snake_densities(thesis_model("cenbc"), "gaussian")  # type: ignore[arg-type]
    if name == "decbc":
        dbn = DBN(roles={"Q": "observed", "O": "input"}, name="DecBC (Fig. 4.2a, clustered)")
        return attach_snake_densities(dbn.add("X[t] -> X[t+1]", "X[t] -> Q[t]", "X[t] -> O[t+1]", "X[t+1] -> O[t+1]"))
    base = thesis_model("disbc-full")
    return base.resized(l=n_joints, name=f"DisBC (Fig. 5.1, {n_joints} links)")  # type: ignore[union-attr]


def head_filter_model(avoid_obstacles: bool, dynamics: RandomWalk | ReflectedRandomWalk) -> DBN:
    """The baselines' model (BF, PFC; Section 4.3.1): CenBC's graph (Fig. 3.1) over the head joint's
    shape ``[1, 2]`` alone, with the head input density (:class:`models.densities.HeadInput`;
    PFC's avoids obstacles) and the Gaussian observation of Section 5.2.3.

    >>> [f.describe() for f in head_filter_model(True, RandomWalk((0.02, 0.04))).factors][2]
    'density O[t] | X[t+1], X[t]: HeadInput (3.13)-(3.14) on the head'
    """
    dbn = DBN(roles={"Q": "observed", "O": "input"}, name="PFC head filter" if avoid_obstacles else "BF head filter")
    dbn.add("X[t] -> X[t+1]", "X[t] -> Q[t]", "X[t] -> O[t]", "X[t+1] -> O[t]")
    dbn.density("X[t+1] | X[t]", dynamics, event_shape=(1, 2))
    dbn.density("Q[t] | X[t]", GaussianObservation())
    return dbn.density("O[t] | X[t+1], X[t]", HeadInput(avoid_obstacles=avoid_obstacles))


def coach_model(modulation: float | tuple[float, float] = 1.0, dynamics_sigma: tuple[float, ...] = tuple(SNAKE_DYNAMICS.sigma),
                bounds: tuple[tuple[float, ...], tuple[float, ...]] | None = None) -> DBN:
    """CCRL's coach (Section 6.2) as the toolkit runs it: CenBC's graph (Fig. 3.1) with the agent's
    action ``A[t] -> X[t+1]`` (Fig. 6.2), the modulated dynamics (6.7)-(6.8) as its transition
    (:class:`models.densities.ModulatedRandomWalk`, ``k = modulation``), the snake input density as
    the interaction function and the Gaussian observation (5.2.3) as the observation function.

    The thesis's coach state is the whole body's ``<gamma, alpha>``; here it is CenBC's shape state
    ``[joints, 2]``, and the action's two increments ``(d_alpha, d_gamma)`` shift every joint's
    amplitude and offset alike. The body's shape is then the same whole-body serpenoid while the
    increments are all the agent does, and with ``k = 0`` the coach is CenBC exactly. ``bounds``
    (``(low, high)`` per component) reflects the step into the gait's range, as CenBC's reflected
    walk does.

    >>> m = coach_model(2.0)
    >>> [f.describe() for f in m.factors][0]
    'density X[t+1] | A[t], X[t]: ModulatedRandomWalk (6.7)-(6.8)'
    """
    dbn = DBN(roles={"Q": "observed", "O": "input", "A": "action"}, name="CCRL coach (Figs. 3.1, 6.2)")
    dbn.add("X[t] -> X[t+1]", "A[t] -> X[t+1]", "X[t] -> Q[t]", "X[t] -> O[t]", "X[t+1] -> O[t]")
    return attach_snake_densities(dbn, "gaussian", dynamics=_modulated(dynamics_sigma, modulation, bounds))  # type: ignore[arg-type]


def _modulated(sigma: tuple[float, ...], modulation: float | tuple[float, float],
               bounds: tuple[tuple[float, ...], tuple[float, ...]] | None) -> ModulatedRandomWalk:
    """The coaches' transition (6.7)-(6.8), reflected into ``bounds`` where given."""
    low, high = bounds if bounds is not None else (None, None)
    return ModulatedRandomWalk(tuple(sigma), modulation, low=low, high=high)


def link_coach_model(n_joints: int, modulation: float | tuple[float, float] = 1.0,
                     dynamics_sigma: tuple[float, ...] = tuple(SNAKE_DYNAMICS.sigma),
                     bounds: tuple[tuple[float, ...], tuple[float, ...]] | None = None) -> DBN:
    """DCRL's coaches (Section 7.2) as the toolkit runs them: DisBC's chain graph (Fig. 5.1) at the
    robot's size, each link's agent's action ``a[t,l] -> x[t+1,l]`` (Fig. 7.4a), the modulated
    dynamics (6.7) per link as the transition, the inter-link likelihood (5.9) as the
    neighbour term of (7.10), and DisBC's observation and input densities. With ``k = 0`` it is
    DisBC; ``bounds`` as in :func:`coach_model`.

    >>> [f.describe() for f in link_coach_model(4).factors][0]
    'density x[t+1,l] | a[t,l], x[t,l]: ModulatedRandomWalk (6.7)-(6.8)'
    """
    if not (isinstance(n_joints, int) and n_joints >= 2):
        raise ModelSpecError(f"n_joints must be an integer >= 2, got {n_joints!r}")
    dbn = DBN(plates={"l": n_joints}, roles={"q": "observed", "o": "input", "a": "action"},
              name=f"DCRL link coaches (Figs. 5.1, 7.4a, {n_joints} links)")
    dbn.add("x[t,l] -> x[t+1,l]", "a[t,l] -> x[t+1,l]", "x[t,l] -> q[t,l]", "x[t,l] -- x[t,l+1]",
            "x[t,l] -> o[t,l]", "x[t+1,l] -> o[t,l]")
    return attach_snake_densities(dbn, "gaussian", dynamics=_modulated(dynamics_sigma, modulation, bounds))  # type: ignore[arg-type]
