"""The thesis's snake densities attached to a snake model: random-walk dynamics (3.11), the
environmental input (3.12)-(3.14) on predicted links, the shape observation (Section 5.2.3, or
the Bhattacharyya measurement (3.15)), and the inter-link likelihood (5.9) on lines between links.

The defaults live in the densities' parameter sets (:mod:`models.densities`); the dynamics
here is the one the controllers run (:data:`SNAKE_DYNAMICS`).

>>> from models.zoo import thesis_model
>>> for f in thesis_model("disbc-full").factors: print(f.describe())
density x[t+1,l] | x[t,l]: RandomWalk (3.11)
density q[t,l] | x[t,l]: GaussianObservation (5.2.3)
density o[t,l] | x[t+1,l], x[t,l]: SnakeInput (3.12)-(3.14)
potential x[t,l] -- x[t,l+1]: GaussianCoupling (5.9)
"""

from __future__ import annotations

from typing import Literal

from models.dbn import DBN
from models.densities import BhattacharyyaMeasurement, GaussianCoupling, GaussianObservation, ModulatedRandomWalk, RandomWalk, SnakeInput
from models.roles import families, model_roles, state_lines

__all__ = ["SNAKE_DYNAMICS", "attach_snake_densities"]

#: the shape state's random walk per update (rad): amplitude 0.02, offset 0.04 (Section 5.2.4)
SNAKE_DYNAMICS = RandomWalk((0.02, 0.04))


def attach_snake_densities(model: DBN, measurement: Literal["gaussian", "bhattacharyya"] = "gaussian",
                           dynamics: RandomWalk | ModulatedRandomWalk = SNAKE_DYNAMICS) -> DBN:
    """Attach the snake densities to ``model``'s families (found from its roles and edges); returns it.
    A state on a plate of links has ``(A, gamma)`` per link, a joint state ``[joints, 2]``."""
    roles = model_roles(model)
    fam = families(model)
    x = roles.state
    model.density(fam[x], dynamics, event_shape=(2,) if roles.plate else None)
    if roles.observation is not None:
        obs = GaussianObservation() if measurement == "gaussian" else BhattacharyyaMeasurement()
        model.density(fam[roles.observation], obs)
    for o in roles.inputs:
        if o in fam:
            model.density(fam[o], SnakeInput())
    for line in state_lines(model, x):
        model.potential(line, GaussianCoupling())
    return model
