"""Conventional baseline: colour blobs, stereo triangulation, Kabsch fit of the marker.

Per ball colour and image: threshold the hue score (:mod:`vergence.vision.hue.color`), take
the largest external contour and its centroid from image moments; undistort the centroids
through the camera's lens model (the rig's ``dist``), triangulate each ball centre with
``cv2.triangulatePoints`` and the rig's projection matrices (Σ_ref); fit the marker pose to
the three centres with the Kabsch/Umeyama least-squares rotation. The estimate is invalid
when any ball is missing in either image; a valid one reports ``fitness = 1`` (the baseline
has no graded match quality).

The centroid of a sphere's image is not exactly the projection of its centre (perspective
shifts it outward by ≈ r·(R/z)·tan(off-axis angle)); with the marker near the image
centre this is well under a pixel.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from vergence.marker import DEFAULT_MARKER, Marker3D
from vergence.spatial import R_to_quat
from vergence.vision.frame import StereoFrame
from vergence.vision.hue.color import HueScorer
from vergence.vision.tracker import PoseEstimate

F64 = NDArray[np.float64]


def kabsch(model_pts: F64, observed: F64) -> tuple[F64, F64]:
    """Rotation R and translation t minimising Σ |R m_i + t − o_i|² (no scaling)."""
    cm = model_pts.mean(axis=0)
    co = observed.mean(axis=0)
    Hm = (model_pts - cm).T @ (observed - co)
    U, _, Vt = np.linalg.svd(Hm)
    d = np.sign(np.linalg.det(Vt.T @ U.T))
    D = np.diag([1.0, 1.0, d])
    R = Vt.T @ D @ U.T
    t = co - R @ cm
    return R, t


class BlobTriangulationTracker:
    """Blob centroids + triangulation + Kabsch (a :class:`~vergence.vision.tracker.PoseTracker`)."""

    name = "blobs"
    off_thread = True
    """``update`` depends only on the frame and this tracker's own state (runner pipeline)."""

    def __init__(
        self,
        marker: Marker3D = DEFAULT_MARKER,
        scorer: HueScorer | None = None,
        threshold: float = 0.5,
        min_area_px: float = 12.0,
    ) -> None:
        self.marker = marker
        self.scorer = scorer or HueScorer.for_marker(marker)
        self.threshold = threshold
        self.min_area_px = min_area_px

    def reset(self, seed: int | None = None) -> None:
        """Stateless: nothing to forget."""

    def centroids(self, rgb: NDArray[np.uint8]) -> F64:
        """(n_balls, 2) blob centroids in pixels (NaN where a ball is not found)."""
        scores = self.scorer.scores(rgb)
        out = np.full((len(self.marker.balls), 2), np.nan)
        for k in range(scores.shape[0]):
            mask = (scores[k] >= self.threshold).astype(np.uint8)
            contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
            if not contours:
                continue
            c = max(contours, key=cv2.contourArea)
            m = cv2.moments(c)
            if m["m00"] < self.min_area_px:
                continue
            out[k] = (m["m10"] / m["m00"], m["m01"] / m["m00"])
        return out

    def update(self, frame: StereoFrame) -> PoseEstimate:
        """Pose of the marker in Σ_ref, or an invalid estimate if a ball is missing."""
        frame.validate()
        cl = self.centroids(frame.left)
        cr = self.centroids(frame.right)
        found = np.isfinite(cl).all(axis=1) & np.isfinite(cr).all(axis=1)
        if not bool(found.all()) or found.shape[0] < 3:
            missing = [f"{b.name} in the {side} image"
                       for side, c in (("left", cl), ("right", cr))
                       for k, b in enumerate(self.marker.balls) if not np.isfinite(c[k]).all()]
            return PoseEstimate.invalid(frame.t, "no blob: " + ", ".join(missing))
        rig = frame.rig
        ul = rig.left.K @ np.vstack([rig.left.normalize(cl).T, np.ones(len(cl))])
        ur = rig.right.K @ np.vstack([rig.right.normalize(cr).T, np.ones(len(cr))])
        Pl, Pr = rig.projection_matrices()
        X = cv2.triangulatePoints(Pl, Pr, ul[:2].copy(), ur[:2].copy())
        if np.any(np.abs(X[3]) < 1e-12):
            return PoseEstimate.invalid(frame.t, "triangulation failed (rays parallel)")
        pts = (X[:3] / X[3]).T
        R, t = kabsch(self.marker.centers(), pts)
        return PoseEstimate(frame.t, t, R_to_quat(R), float(found.mean()), True)
