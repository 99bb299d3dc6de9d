"""The observed shape ``Q_t`` (Section 3.3.2): amplitude and offset per joint, fitted from the
recent joint angles.

Over a window of recent samples, each joint's angle is fitted by least squares to
``a sin(omega t) + b cos(omega t) + gamma`` (the serpenoid curve (1.11) with its phase
absorbed into ``a, b``); the amplitude is ``sqrt(a^2 + b^2)`` and the offset ``gamma``. One
design matrix serves every joint, so the fit is one ``lstsq`` with a column per joint.

>>> import numpy as np
>>> fit = ShapeFitter(n_joints=2, omega=np.pi, window=2.0)
>>> for k in range(201):
...     t = 0.01 * k
...     fit.add(t, np.array([0.5 * np.sin(np.pi * t - 0.3) + 0.1, 0.2 * np.sin(np.pi * t - 0.6) - 0.05]))
>>> np.round(fit.shape(), 3)
array([[ 0.5 ,  0.1 ],
       [ 0.2 , -0.05]])
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

__all__ = ["ShapeFitter"]


class ShapeFitter:
    """Keeps a window of ``(time, joint angles)`` samples and fits ``[n_joints, 2]`` (amplitude, offset).

    ``window`` is in seconds (default: one gait period); a fit needs at least ``min_fraction``
    of the window and returns None before that, or when the samples are not finite.
    """

    def __init__(self, n_joints: int, omega: float = math.pi, window: float | None = None, min_fraction: float = 0.5):
        if n_joints < 1:
            raise ValueError(f"n_joints must be positive, got {n_joints}")
        if not (omega > 0 and math.isfinite(omega)):
            raise ValueError(f"omega must be a positive number (rad/s), got {omega}")
        self.n_joints, self.omega = n_joints, omega
        self.window = 2 * math.pi / omega if window is None else float(window)
        if not self.window > 0:
            raise ValueError(f"window must be positive (s), got {window}")
        self.min_fraction = min_fraction
        self._t: deque[float] = deque()
        self._q: deque[np.ndarray] = deque()

    def reset(self) -> None:
        self._t.clear()
        self._q.clear()

    def add(self, t: float, joint_angles: np.ndarray) -> None:
        """Record a sample; non-finite samples (a lost reading) are skipped."""
        q = np.asarray(joint_angles, dtype=float)
        if q.shape != (self.n_joints,):
            raise ValueError(f"expected {self.n_joints} joint angles, got shape {q.shape}")
        if not np.all(np.isfinite(q)):
            return
        if self._t and t <= self._t[-1]:  # a held (dropped or delayed) reading repeats its time
            return
        self._t.append(float(t))
        self._q.append(q)
        while self._t and self._t[0] < t - self.window:
            self._t.popleft()
            self._q.popleft()

    def shape(self) -> np.ndarray | None:
        """``[n_joints, 2]`` amplitude (rad, >= 0) and offset (rad), or None without enough data."""
        if len(self._t) < 3 or self._t[-1] - self._t[0] < self.min_fraction * self.window:
            return None
        t = np.fromiter(self._t, dtype=float, count=len(self._t))
        wt = self.omega * t
        design = np.stack([np.sin(wt), np.cos(wt), np.ones_like(t)], axis=1)
        coef, *_ = np.linalg.lstsq(design, np.stack(self._q), rcond=None)  # [3, n_joints]
        out = np.stack([np.hypot(coef[0], coef[1]), coef[2]], axis=1)
        return out if np.all(np.isfinite(out)) else None
