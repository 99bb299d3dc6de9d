"""The kinematic model's gains measured on the simulated robot (``models.kinematics``).

The filters predict where the body will be ``horizon`` seconds ahead from a shape particle
(amplitude ``A``, offset ``gamma`` per joint). Two numbers of that model belong to the robot and
the floor, not to the geometry: the forward speed a given amplitude produces and the turn rate a
given offset produces. This module measures both with the open-loop serpenoid gait (1.11) in the
``open`` scene and fits the model's forms by least squares:

- forward speed ``v(A) = speed_offset + speed_gain * A`` (m/s): the body's centroid's
  displacement over the run after a settling time, divided by the time;
- turn rate ``-turn_gain * gamma`` (rad/s): the slope of the body's direction of travel
  (:func:`models.kinematics.travel_heading`) against time.

``bench/gait_calibration.py`` runs it for the presets and writes ``docs/results/gait-calibration.md``;
the defaults of :class:`models.kinematics.SnakeGeometry` are its ACM-R5 fit.

>>> fit_line([0.2, 0.4, 0.6], [0.7, 0.8, 0.9])
(0.6, 0.5)
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np

__all__ = ["GaitSample", "measure_gait", "fit_line", "fit_gait_model", "travel_headings", "MEASURED_GAINS"]

#: per robot preset, the fit of ``bench/gait_calibration.py`` (``docs/results/gait-calibration.md``):
#: forward speed ``speed_offset + speed_gain * A`` (m/s) and turn rate ``-turn_gain * gamma`` (rad/s);
#: the tests measure them again
MEASURED_GAINS: dict[str, dict[str, float]] = {
    "acm-r5": {"speed_offset": 0.618, "speed_gain": 0.084, "turn_gain": 3.48},
    "jaw-i": {"speed_offset": 0.150, "speed_gain": 0.069, "turn_gain": 2.29},
}


@dataclass(frozen=True)
class GaitSample:
    """One open-loop run at a constant shape: its forward speed (m/s) and turn rate (rad/s)."""

    robot: str
    amplitude: float
    offset: float
    speed: float
    turn_rate: float

    def as_dict(self) -> dict[str, float | str]:
        return asdict(self)


def travel_headings(link_xy: np.ndarray) -> np.ndarray:
    """The body's direction of travel per sample ``[T]`` (rad, unwrapped) from link centres
    ``[T, links, 2]`` (head first): the circular mean of the directions from each link to the one
    ahead of it."""
    d = link_xy[:, :-1, :] - link_xy[:, 1:, :]
    yaw = np.arctan2(d[..., 1], d[..., 0])
    return np.unwrap(np.arctan2(np.sin(yaw).mean(-1), np.cos(yaw).mean(-1)))


def measure_gait(robot: str, amplitude: float, offset: float = 0.0, seconds: float = 8.0, settle: float = 2.0,
                 seed: int = 0) -> GaitSample:
    """Run the serpenoid gait at the constant shape (``amplitude``, ``offset``) on every joint for
    ``seconds`` in the ``open`` scene and measure the speed and turn rate after ``settle`` s."""
    from pgm_snake.controllers.base import GaitController, GaitSettings
    from pgm_snake.loop import run_loop
    from robots.sim import SnakeSim

    if not (math.isfinite(amplitude) and amplitude >= 0 and math.isfinite(offset)):
        raise ValueError(f"amplitude must be a non-negative number and offset a number, got {amplitude!r}, {offset!r}")
    if not (seconds > settle >= 0):
        raise ValueError(f"seconds ({seconds!r}) must exceed settle ({settle!r}) >= 0")

    class ConstantShape(GaitController):
        def reset(self, robot_, observation) -> None:
            super().reset(robot_, observation)
            self.shape = np.tile([amplitude, offset], (self.n_joints, 1))

    gait = GaitSettings(amplitude=amplitude, min_amplitude=0.0, max_amplitude=max(amplitude, 0.6),
                        max_offset=max(abs(offset), 0.5))
    sim = SnakeSim(robot, "open", seed=seed)
    try:
        run_loop(sim, ConstantShape(gait), seconds, reset_seed=seed)
        a = sim.trajectory.arrays()
    finally:
        sim.close()
    t, xy = np.asarray(a["time"]), np.asarray(a["link_xy"])
    k = int(np.searchsorted(t, settle))
    centroid = xy.mean(axis=1)
    speed = float(np.linalg.norm(centroid[-1] - centroid[k]) / (t[-1] - t[k]))
    turn = float(np.polyfit(t[k:], travel_headings(xy[k:]), 1)[0])
    return GaitSample(robot, float(amplitude), float(offset), speed, turn)


def fit_line(x: Sequence[float], y: Sequence[float], through_origin: bool = False) -> tuple[float, float]:
    """Least-squares ``y = intercept + slope * x``; ``through_origin`` fixes the intercept at 0.
    Returns ``(intercept, slope)`` rounded to 4 decimals."""
    x_, y_ = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    if x_.shape != y_.shape or x_.ndim != 1 or len(x_) < (1 if through_origin else 2):
        raise ValueError(f"fit_line needs matching 1-d samples, at least {1 if through_origin else 2}, got {x_.shape} and {y_.shape}")
    if through_origin:
        return 0.0, round(float(x_ @ y_ / (x_ @ x_)), 4)
    slope, intercept = np.polyfit(x_, y_, 1)
    return round(float(intercept), 4), round(float(slope), 4)


def fit_gait_model(samples: Sequence[GaitSample], amplitude_range: tuple[float, float] = (0.2, 0.6)) -> dict[str, float]:
    """``speed_offset``, ``speed_gain`` (from the straight runs, ``offset == 0``, with the
    amplitude inside ``amplitude_range``: the range the controllers keep it in) and ``turn_gain``
    (from the turning runs, through the origin: ``turn_rate = -turn_gain * offset``)."""
    lo, hi = amplitude_range
    straight = [s for s in samples if s.offset == 0.0 and lo - 1e-9 <= s.amplitude <= hi + 1e-9]
    turning = [s for s in samples if s.offset != 0.0]
    if len(straight) < 2 or not turning:
        raise ValueError("fit_gait_model needs at least two straight runs inside the amplitude range and one turning run")
    speed_offset, speed_gain = fit_line([s.amplitude for s in straight], [s.speed for s in straight])
    _, turn = fit_line([s.offset for s in turning], [s.turn_rate for s in turning], through_origin=True)
    return {"speed_offset": speed_offset, "speed_gain": speed_gain, "turn_gain": -turn}
