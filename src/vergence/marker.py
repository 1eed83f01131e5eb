"""The 3D marker of the seeds: a red, a green and a blue ball (seed 000 Fig. 2, seed 001 Fig. 6).

The seeds do not print the marker's dimensions in text, so vergence fixes its own and
documents them here. The marker frame Σ_M follows the camera/hand convention of the
seeds (z along the viewing direction, x to the right, y down as seen from the
cameras): with the desired relation ``Ed ψ_M = [0, −100 mm, 545 mm, 0, 0, 0]`` the
marker's balls lie in its x-y plane, facing the cameras.

Default geometry (metres, marker frame)::

    red    ( 0.000, -0.060, 0.0)   radius 0.020   top
    green  (-0.060,  0.035, 0.0)   radius 0.020   bottom left
    blue   ( 0.060,  0.035, 0.0)   radius 0.020   bottom right

The triangle is not symmetric under a half turn, so the colours fix the orientation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True)
class Ball:
    """One coloured ball of the marker."""

    name: str
    rgb: tuple[float, float, float]
    """Surface colour, 0..1 per channel (what the simulator paints)."""
    hue_deg: float
    """Expected hue in degrees, 0..360 (what the tracker looks for)."""
    center: tuple[float, float, float]
    """Centre in the marker frame Σ_M, metres."""
    radius: float
    """Radius in metres."""


@dataclass(frozen=True)
class Marker3D:
    """A rigid set of coloured balls."""

    balls: tuple[Ball, ...]

    def centers(self) -> NDArray[np.float64]:
        """(n, 3) ball centres in Σ_M."""
        return np.array([b.center for b in self.balls], dtype=np.float64)

    def radii(self) -> NDArray[np.float64]:
        return np.array([b.radius for b in self.balls], dtype=np.float64)

    def hues_deg(self) -> NDArray[np.float64]:
        return np.array([b.hue_deg for b in self.balls], dtype=np.float64)

    def scaled(self, s: float) -> Marker3D:
        """The same marker ``s`` times larger about its origin (centres and radii)."""
        return Marker3D(tuple(Ball(b.name, b.rgb, b.hue_deg, (b.center[0] * s, b.center[1] * s,
                                                                b.center[2] * s), b.radius * s)
                              for b in self.balls))


DEFAULT_MARKER = Marker3D(
    balls=(
        Ball("red", (0.85, 0.05, 0.05), 0.0, (0.0, -0.060, 0.0), 0.020),
        Ball("green", (0.05, 0.75, 0.05), 120.0, (-0.060, 0.035, 0.0), 0.020),
        Ball("blue", (0.05, 0.10, 0.85), 240.0, (0.060, 0.035, 0.0), 0.020),
    )
)
