"""The serpenoid curve (1.11): the joint angles of lateral undulation.

``theta^l(t) = A^l sin(omega t + l beta) + gamma^l`` for joints ``l = 1..L`` numbered from the
head. With joints numbered from the head, the wave must run towards the tail for the robot
to move head first, which needs ``beta < 0``; the default phase lag is ``-2 pi / L``.

>>> import numpy as np
>>> np.round(serpenoid(0.0, amplitude=0.5, offset=0.1, n_joints=4), 3)
array([-0.4,  0.1,  0.6,  0.1])
"""

from __future__ import annotations

import numpy as np

__all__ = ["serpenoid"]


def serpenoid(
    t: float,
    amplitude: float | np.ndarray,
    offset: float | np.ndarray = 0.0,
    n_joints: int | None = None,
    omega: float = np.pi,
    beta: float | None = None,
) -> np.ndarray:
    """Joint angles (rad) at time ``t`` (s); ``amplitude`` and ``offset`` are scalars or per-joint.

    ``omega`` is the temporal frequency (rad/s), ``beta`` the phase lag between joints (rad).
    """
    amplitude = np.asarray(amplitude, dtype=float)
    offset = np.asarray(offset, dtype=float)
    n = n_joints or max(amplitude.size, offset.size)
    if n < 1:
        raise ValueError("serpenoid needs at least one joint")
    if beta is None:
        beta = -2.0 * np.pi / n
    l = np.arange(1, n + 1)
    return amplitude * np.sin(omega * t + l * beta) + offset
