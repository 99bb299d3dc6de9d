"""The coach RL layer (chapters 6-7): agents trained with Stable-Baselines3's A2C on the
simulation, with a compiled filter as the coach (CCRL) or without one (MFRL), and the per-link
shared policy without a coach (DLDC).

- :mod:`pgm_snake.rl.coach`: :class:`CoachWrapper` puts a :class:`~pgm_snake.controllers.CoachController`
  on ``PgmSnake/SnakeNav-v0`` (shape actions) per episode, by a schedule;
- :mod:`pgm_snake.rl.links`: :class:`CoachedLinksEnv`, the per-link PettingZoo environment with
  DCRL's per-link coaches, and :class:`LinksVecEnv`, its agents as the sub-environments of one
  policy shared by the links (DCRL, DLDC);
- :mod:`pgm_snake.rl.rllib`: the same shared policy trained with Ray RLlib's APPO (the ``rllib`` extra);
- :mod:`pgm_snake.rl.training`: :func:`train` (``pgm-snake train``) with checkpoints, a learning
  curve and the convergence protocol.
"""

from pgm_snake.rl.coach import SCHEDULES, CoachWrapper, make_nav_env
from pgm_snake.rl.links import CoachedLinksEnv, LinksVecEnv
from pgm_snake.rl.training import METHODS, TrainConfig, TrainResult, train

__all__ = ["SCHEDULES", "CoachWrapper", "make_nav_env", "CoachedLinksEnv", "LinksVecEnv", "METHODS", "TrainConfig", "TrainResult", "train"]
