"""A stereo frame: two RGB images and the rig as it was at exposure."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from vergence.errors import ImageError
from vergence.vision.camera import CameraIntrinsics, StereoRig


def check_image(img: object, cam: CameraIntrinsics, side: str) -> NDArray[np.uint8]:
    """Validate one RGB image against its camera: (H, W, 3) uint8, right size.

    Raises :class:`ImageError` naming what is wrong and what was expected.
    """
    if not isinstance(img, np.ndarray):
        raise ImageError(f"{side} image must be a numpy array, got {type(img).__name__}")
    if img.dtype != np.uint8:
        raise ImageError(
            f"{side} image must be uint8 RGB (0..255), got dtype {img.dtype}; "
            "convert with (img * 255).clip(0, 255).astype(np.uint8) if it is float 0..1"
        )
    if img.ndim != 3 or img.shape[2] != 3:
        raise ImageError(f"{side} image must have shape (H, W, 3) RGB, got {img.shape}")
    if img.shape[:2] != (cam.height, cam.width):
        raise ImageError(
            f"{side} image is {img.shape[1]}x{img.shape[0]} but its camera is "
            f"{cam.width}x{cam.height}; fix the rig's intrinsics or resize the image"
        )
    return img


@dataclass(frozen=True)
class StereoFrame:
    """Left/right RGB images (H, W, 3) uint8 captured at time ``t`` (s)."""

    t: float
    left: NDArray[np.uint8]
    right: NDArray[np.uint8]
    rig: StereoRig
    index: int = 0

    def validate(self) -> StereoFrame:
        check_image(self.left, self.rig.left, "left")
        check_image(self.right, self.rig.right, "right")
        if not np.isfinite(self.t):
            raise ImageError(f"frame time must be finite, got {self.t}")
        return self
