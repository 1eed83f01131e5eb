"""The renderer's own render path gives the same bytes as ``mujoco.Renderer`` (what the
simulated cameras used before): same calls, one context switch per pair, a framebuffer of
the images' size, one flip."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from vergence.sim.ik import solve_hand_ik
from vergence.sim.motion import seed_T_E0, seed_T_M0
from vergence.sim.render import StereoRenderer
from vergence.sim.world import SimWorld
from vergence.systems.pa10 import Q_START_GUESS


def _reference(w: SimWorld, side: str) -> np.ndarray:
    intr = w.spec.intrinsics
    with mujoco.Renderer(w.model, height=intr.height, width=intr.width) as r:
        r.update_scene(w.data, camera=w.cam_ids[side])
        return r.render().copy()


@pytest.mark.parametrize("head", [(0.0, 0.0, 0.0), (-0.15, -0.2, 0.22), (0.1, 0.05, 0.3)])
def test_pair_equals_mujoco_renderer(head: tuple[float, float, float]) -> None:
    w = SimWorld()
    q = solve_hand_ik(w, seed_T_E0(), Q_START_GUESS)
    q[7:] = head
    w.set_q(q)
    w.set_target(seed_T_M0())
    w.forward()
    off = (w.model.vis.global_.offwidth, w.model.vis.global_.offheight)
    with StereoRenderer(w) as r:
        frame = r.capture()
        one = r.render("right")
    assert (w.model.vis.global_.offwidth, w.model.vis.global_.offheight) == off  # restored
    for side, img in (("left", frame.left), ("right", frame.right)):
        ref = _reference(w, side)
        assert img.shape == ref.shape and img.dtype == ref.dtype
        assert np.array_equal(img, ref), f"{side} image differs from mujoco.Renderer's"
        assert img.flags.c_contiguous
    assert np.array_equal(one, frame.right)
    assert frame.left.std() > 1 and not np.array_equal(frame.left, frame.right)
