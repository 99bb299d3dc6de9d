"""Controllers: the serpenoid gait (1.11) steered by a compiled Bayesian filter (CenBC, DecBC,
DisBC) or by a baseline (open loop, SCC, BF, PFC)."""

from pgm_snake.controllers.base import ControllerError, GaitController, GaitSettings, clamp_shape
from pgm_snake.controllers.baselines import HeadFilterController, SCCSettings, ShapeCompliantController
from pgm_snake.controllers.bayesian import BAYESIAN, BayesianController, BayesianSettings, surroundings_from
from pgm_snake.controllers.coach import CoachController
from pgm_snake.controllers.registry import CONTROLLERS, DEFAULT_PARTICLES, NO_PARTICLES, make_controller
from pgm_snake.controllers.shape import ShapeFitter

__all__ = ["ControllerError", "GaitController", "GaitSettings", "clamp_shape", "BAYESIAN", "BayesianController",
           "BayesianSettings", "surroundings_from", "CoachController", "ShapeFitter", "HeadFilterController", "SCCSettings",
           "ShapeCompliantController", "CONTROLLERS", "DEFAULT_PARTICLES", "NO_PARTICLES", "make_controller"]
