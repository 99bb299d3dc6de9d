"""The model zoo: the thesis's graphical models and the Markov properties their derivations use."""

from models.zoo.controllers import CONTROLLER_MODELS, coach_model, controller_model, head_filter_model, link_coach_model
from models.zoo.derivations import DERIVATION_CLAIMS, DerivationClaim, DerivationRow, decompositions, verify
from models.zoo.snake import SNAKE_DYNAMICS, attach_snake_densities
from models.zoo.thesis import READINGS, THESIS_MODELS, ModelSpec, thesis_model

__all__ = [
    "CONTROLLER_MODELS", "controller_model", "head_filter_model", "coach_model", "link_coach_model", "READINGS", "THESIS_MODELS", "ModelSpec", "thesis_model",
    "SNAKE_DYNAMICS", "attach_snake_densities", "DERIVATION_CLAIMS", "DerivationClaim", "DerivationRow", "verify", "decompositions",
]
