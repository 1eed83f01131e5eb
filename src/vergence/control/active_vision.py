"""Active vision of seed 004 Sect. 2.1: the pan/tilt head keeps a point in view (eq. 4).

Pan and tilt rates proportional to the point's mean image position in the two cameras::

    α̇ = k_α · ½ (x_L + x_R),    β̇ = −k_β · ½ (y_L + y_R)

with image coordinates relative to the principal point (x right, y down). The seed prints a
minus sign on α̇ as well; with its own eq. 9 (``Ry(α) Rx(β)``) a positive α turns the optical
axis towards +x, so a point right of the centre needs α̇ > 0: the sign here is the one that
centres the point under eq. 9 (the seed's α̇ sign belongs to an axis convention it does not
print). ``k`` is given as ``k · f`` (1/s): the rate that removes an angular offset of
``x / f`` rad in ``1 / (k f)`` s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from vergence.vision.points import H_CB, StereoModel, project

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class GazeGains:
    k_f: float = 3.0
    """k_α f = k_β f (1/s)."""
    rate_max: float = 2.0
    """Largest pan/tilt rate commanded (rad/s)."""


def gaze_rates(
    model: StereoModel, gains: GazeGains, x_l: float, y_l: float, x_r: float, y_r: float
) -> tuple[float, float]:
    """Eq. 4 from measured image coordinates (pixels relative to the principal point)."""
    k = gains.k_f / model.f
    a = k * 0.5 * (x_l + x_r)
    b = -k * 0.5 * (y_l + y_r)
    m = gains.rate_max
    return float(np.clip(a, -m, m)), float(np.clip(b, -m, m))


def gaze_at(model: StereoModel, gains: GazeGains, alpha: float, beta: float, p_B: F64) -> tuple[float, float]:
    """Eq. 4 for a point known in the base frame B (a stored or estimated position): its image
    coordinates by eq. 9 and eq. 5-6 at the head's current angles."""
    p_C = H_CB(alpha, beta).T @ np.asarray(p_B, dtype=np.float64)
    uv_l, uv_r = project(model, p_C[None, :])
    if not np.isfinite(uv_l).all():
        return 0.0, 0.0
    return gaze_rates(
        model,
        gains,
        uv_l[0, 0] - model.cx,
        uv_l[0, 1] - model.cy,
        uv_r[0, 0] - model.cx,
        uv_r[0, 1] - model.cy,
    )
