"""Open-loop eye motors in the loop (seed 000 Sect. 3.2, seed 001 Sect. 3.2; ``[camera]``
``eye_open_loop``).

The seeds' camera motors are open loop: "it is controlled to rotate a certain degree without
getting the actual angle during the rotation, which makes the accurate camera angle cannot be
got. Therefore, the desired camera angles are input in every 33 ms limited to a certain value"
(seed 000 Sect. 3.2). The system then knows the head angles only as the sum of what it
commanded. Two places use them, and both are wrapped here so that neither sees the simulated
joints' true angles:

* :class:`OpenLoopEyesController` wraps a hand-eye controller: the eye loop (seed 001
  eq. 18-20) compares its desired angles with the *believed* angles, and the increment it
  commands each frame goes through :class:`~vergence.sim.optics.OpenLoopEyeAngles` (step limit,
  scale error, step noise) before the head joints run it;
* :class:`BelievedRigSource` wraps the stereo source: the rig handed to the tracker places the
  cameras at the believed head angles (forward kinematics of the head on a scratch copy of the
  model), so the pose estimate in Σ_E carries the angle error, as it would on the real head.

Truth stays apart: the simulated joints move by what the motors actually ran (the recorder
keeps their true angles), and the run file's frame rows store the rig the tracker was told.
The arm is untouched (its joints are read back, seed 000 eq. 6).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray

from vergence.control.controller import Observation
from vergence.control.hand_eye import HandEyeController
from vergence.robots.protocols import JointCommand, JointState, StereoSource
from vergence.sim.optics import OpenLoopEyeAngles
from vergence.sim.world import SimWorld
from vergence.spatial import inv_T
from vergence.vision.camera import StereoRig
from vergence.vision.frame import StereoFrame

F64 = NDArray[np.float64]


class OpenLoopEyesController:
    """A :class:`~vergence.control.controller.Controller` whose head group runs open loop.

    ``inner`` is the system's hand-eye controller (its eye loop updates once per frame); it
    is shown the joint state with the head's angles replaced by the believed ones (and their
    rate by the last commanded increment over the frame period). At each frame, after
    ``inner`` has updated its eye command, that command (rad/s, held for the frame) becomes
    one increment of ``angles``; the head joints then get the velocity the motors actually
    run, until the next frame.
    """

    def __init__(self, inner: HandEyeController, angles: OpenLoopEyeAngles, head: slice) -> None:
        self.inner = inner
        self.angles = angles
        self.head = head
        self._rate = np.zeros_like(angles.believed)
        self._actual = np.zeros_like(angles.believed)
        self._err: list[F64] = []
        """Per frame: true − believed head angles (for the run file's outcome only; the
        controllers never see it)."""

    def _believed_state(self, state: JointState) -> JointState:
        q, qd = state.q.copy(), state.qd.copy()
        q[self.head] = self.angles.believed
        qd[self.head] = self._rate
        return JointState(state.t, q, qd)

    def observe(self, obs: Observation | None, state: JointState) -> None:
        self._err.append(state.q[self.head] - self.angles.believed)
        st = self._believed_state(state)
        self.inner.observe(obs, st)
        cmd = self.inner.eye.command()  # the eye loop's held command (eq. 18-20), rad/s
        before = self.angles.believed
        self._actual = self.angles.command(cmd)
        self._rate = (self.angles.believed - before) / self.angles.period_s

    def command(self, state: JointState) -> JointCommand:
        out = self.inner.command(self._believed_state(state))
        qd = np.array(out.qd, dtype=np.float64)
        qd[self.head] = self._actual
        q = None
        if out.q is not None:  # position-servoed head: servo to where the motors should be
            q = np.array(out.q, dtype=np.float64)
            q[self.head] = state.q[self.head] + self._actual * self.angles.period_s
        return JointCommand(qd, q)

    def angle_error(self) -> dict[str, list[float]]:
        """The head's true − believed angles over the run so far, per joint (rad): RMS, largest
        magnitude and last value; empty before the first frame."""
        if not self._err:
            return {}
        e = np.array(self._err)
        return {"rms_rad": np.sqrt(np.mean(e**2, axis=0)).tolist(),
                "max_rad": np.abs(e).max(axis=0).tolist(), "final_rad": e[-1].tolist()}

    def desired_pose(self) -> F64 | None:
        return self.inner.desired_pose()

    def task_error(self) -> F64:
        return self.inner.task_error()


class _HeadKinematics:
    """Camera poses in Σ_ref for given head angles, on a scratch copy of the world's data."""

    def __init__(self, world: SimWorld, head: slice) -> None:
        self.world = world
        self.data = mujoco.MjData(world.model)
        self.qadr = world.qadr[head]

    def rig(self, told: StereoRig, believed: F64) -> StereoRig:
        """``told`` (the rig at the world's true angles, possibly with a calibration error
        applied after the kinematics) moved to the believed head angles: each camera pose is
        left-multiplied by T_ref_cam(believed) · T_ref_cam(true)⁻¹."""
        true, bel = self._cameras(None), self._cameras(believed)
        return replace(told, T_ref_left=bel[0] @ inv_T(true[0]) @ told.T_ref_left,
                       T_ref_right=bel[1] @ inv_T(true[1]) @ told.T_ref_right)

    def _cameras(self, head_q: F64 | None) -> tuple[F64, F64]:
        """(left, right) ``ref T_cam`` with the head at ``head_q`` (None: the world's angles),
        both computed here the same way so that equal angles give bit-equal poses."""
        w, d = self.world, self.data
        d.qpos[:] = w.data.qpos
        if head_q is not None:
            d.qpos[self.qadr] = head_q
        mujoco.mj_kinematics(w.model, d)
        mujoco.mj_camlight(w.model, d)  # camera poses (not part of mj_kinematics)
        T_rw = inv_T(w.site_pose(w.ref_site, d))
        return T_rw @ w.camera_pose("left", d), T_rw @ w.camera_pose("right", d)


class BelievedRigSource:
    """A :class:`~vergence.robots.protocols.StereoSource` whose frames carry the rig at the
    believed head angles (the images are the inner source's, made at the true angles)."""

    def __init__(self, inner: StereoSource, world: SimWorld, angles: OpenLoopEyeAngles,
                 head: slice) -> None:
        self.inner = inner
        self.world = world
        self.angles = angles
        self.head = head
        self.has_images = inner.has_images
        self._kin = _HeadKinematics(world, head)

    def _rig(self, told: StereoRig) -> StereoRig:
        return self._kin.rig(told, self.angles.believed)

    def capture(self) -> StereoFrame:
        f = self.inner.capture()
        return replace(f, rig=self._rig(f.rig))

    def close(self) -> None:
        self.inner.close()


class StagedBelievedRigSource(BelievedRigSource):
    """:class:`BelievedRigSource` for a two-stage source (``expose`` here, ``develop`` on the
    tracker's thread): the believed rig is put into the exposure, at its instant."""

    def expose(self) -> Any:
        e = self.inner.expose()  # type: ignore[attr-defined]
        return replace(e, rig=self._rig(e.rig))

    def develop(self, exposure: Any) -> StereoFrame:
        return self.inner.develop(exposure)  # type: ignore[attr-defined, no-any-return]

    def close_thread(self) -> None:
        close = getattr(self.inner, "close_thread", None)
        if close is not None:
            close()


def open_loop_eyes(controller: HandEyeController, source: StereoSource, world: SimWorld,
                   angles: OpenLoopEyeAngles, head: slice
                   ) -> tuple[OpenLoopEyesController, StereoSource]:
    """The system's controller and source with the head group run open loop."""
    src: BelievedRigSource
    if hasattr(source, "expose") and hasattr(source, "develop"):
        src = StagedBelievedRigSource(source, world, angles, head)
    else:
        src = BelievedRigSource(source, world, angles, head)
    return OpenLoopEyesController(controller, angles, head), src
