"""An example adapter for a real arm's joint-velocity interface, and a stand-in arm to test it.

What a user implements to drive a real PA-10 (or another arm) from the closed loop is a
:class:`VelocityDriver`: the few calls the arm's controller box offers (receive the measured
joint state each servo cycle, send joint velocities, stop). :class:`VelocityArmRobot` turns
any driver into a :class:`~vergence.robots.protocols.Robot`: it answers poses and Jacobians
from the system's model at the measured joints (:class:`~vergence.robots.kinematic.KinematicModel`),
lets the arm's cycle pace the loop, and checks every command once more before it leaves
(a last line behind the loop's :class:`~vergence.control.safety.SafetyLayer`, which must stay
in front of it).

:class:`UdpVelocityDriver` is one such driver, for a box that speaks this datagram protocol
(little-endian; ``n`` joints in the system's joint order):

* state, arm → host, once per servo cycle: ``b"VST1"``, ``uint32 seq``, ``float64 t`` (the
  arm's clock, s), ``n × float64 q`` (rad), ``n × float64 q̇`` (rad/s);
* command, host → arm, in answer to state ``seq``: ``b"VCM1"``, ``uint32 seq``,
  ``n × float64 q̇_d`` (rad/s).

A real box has its own protocol (a vendor SDK, a fieldbus, ROS): write a driver with the same
three calls around it. :class:`FakeVelocityArm` plays such a box on 127.0.0.1 (a perfect
velocity integrator that answers each command with the next state and counts every command
beyond the limits it was given), for the tests and ``examples/udp_velocity_arm.py``.

Guarantees of :class:`VelocityArmRobot`:

* a command with a non-finite entry or a speed beyond ``limits.qd_max`` is never sent: the
  arm gets zero velocity instead and :class:`~vergence.errors.SafetyError` stops the run
  (with the loop's safety layer in front this does not happen; it catches a path that
  bypassed it);
* a measured joint outside ``[q_min, q_max]`` stops the run the same way;
* no state from the arm within ``timeout`` seconds (a dead link, a stopped box) sends zero
  velocity and raises :class:`SafetyError`;
* :meth:`VelocityArmRobot.close` sends zero velocity.

Cycles the host missed (the loop busy longer than one period, e.g. rendering or tracking a
frame) show as gaps in ``seq``; they are counted in :attr:`VelocityArmRobot.missed_cycles`, and
the arm keeps the last velocity it was sent (a real box's own watchdog must stop it when the
host goes quiet).
"""

from __future__ import annotations

import socket
import struct
import threading
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from vergence.errors import SafetyError
from vergence.robots.joints import JointLayout
from vergence.robots.kinematic import KinematicModel, ModelFrames
from vergence.robots.limits import JointLimits
from vergence.robots.protocols import JointCommand, JointState

F64 = NDArray[np.float64]

STATE_MAGIC = b"VST1"
COMMAND_MAGIC = b"VCM1"


class VelocityDriver(Protocol):
    """The calls a joint-velocity arm interface offers (see the module docstring)."""

    def receive(self, timeout: float) -> tuple[int, JointState] | None:
        """The arm's next state packet ``(seq, state)``, newest first; None if none came
        within ``timeout`` seconds."""
        ...

    def send_velocity(self, seq: int, qd: F64) -> None:
        """Joint velocities (rad/s), answering state ``seq``."""
        ...

    def close(self) -> None:
        ...


def pack_state(seq: int, t: float, q: F64, qd: F64) -> bytes:
    n = len(q)
    return STATE_MAGIC + struct.pack(f"<Id{n}d{n}d", seq, t, *q, *qd)


def unpack_state(data: bytes, n: int) -> tuple[int, JointState] | None:
    """``(seq, state)`` of a state datagram of ``n`` joints, None for anything else."""
    if len(data) != 4 + struct.calcsize(f"<Id{2 * n}d") or data[:4] != STATE_MAGIC:
        return None
    v = struct.unpack(f"<Id{2 * n}d", data[4:])
    return int(v[0]), JointState(float(v[1]), np.array(v[2:2 + n]), np.array(v[2 + n:]))


def pack_command(seq: int, qd: F64) -> bytes:
    return COMMAND_MAGIC + struct.pack(f"<I{len(qd)}d", seq, *qd)


def unpack_command(data: bytes, n: int) -> tuple[int, F64] | None:
    if len(data) != 4 + struct.calcsize(f"<I{n}d") or data[:4] != COMMAND_MAGIC:
        return None
    v = struct.unpack(f"<I{n}d", data[4:])
    return int(v[0]), np.array(v[1:])


class UdpVelocityDriver:
    """:class:`VelocityDriver` over the datagram protocol of the module docstring: listens on
    ``bind`` for state packets and sends commands to ``arm`` (host, port)."""

    def __init__(self, n_joints: int, arm: tuple[str, int], bind: tuple[str, int] = ("0.0.0.0", 0)) -> None:
        self.n = n_joints
        self.arm = arm
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(bind)

    @property
    def address(self) -> tuple[str, int]:
        host, port = self.sock.getsockname()[:2]
        return str(host), int(port)

    def receive(self, timeout: float) -> tuple[int, JointState] | None:
        """The newest valid state packet waiting (older ones are dropped), else wait up to
        ``timeout`` for one."""
        newest: tuple[int, JointState] | None = None
        self.sock.settimeout(timeout)
        while True:
            try:
                data = self.sock.recv(65536)
            except (TimeoutError, BlockingIOError):
                return newest
            pkt = unpack_state(data, self.n)
            if pkt is not None and (newest is None or pkt[0] > newest[0]):
                newest = pkt
            if newest is not None:
                self.sock.settimeout(0.0)  # drain what is already queued, then stop

    def send_velocity(self, seq: int, qd: F64) -> None:
        self.sock.sendto(pack_command(seq, qd), self.arm)

    def close(self) -> None:
        self.sock.close()


class VelocityArmRobot(ModelFrames):
    """A :class:`~vergence.robots.protocols.Robot` over a :class:`VelocityDriver`.

    ``model``: the system's kinematics, set to every measured state; ``limits``: the arm's
    joint limits (the same the loop's safety layer uses); ``period``: the arm's servo cycle
    (s); ``timeout``: the longest wait for a state packet before the run stops.
    """

    def __init__(self, driver: VelocityDriver, model: KinematicModel, limits: JointLimits,
                 period: float, timeout: float = 0.5) -> None:
        if not period > 0:
            raise ValueError(f"period must be > 0 s, got {period}")
        self.driver = driver
        self.model = model
        self.layout: JointLayout = model.layout
        self.limits = limits
        self.period = float(period)
        self.timeout = float(timeout)
        self.missed_cycles = 0
        """Servo cycles of the arm that got no command (gaps in its packets' seq)."""
        self.sent = 0
        self._seq = -1
        self._state = self._wait()

    def _wait(self) -> JointState:
        pkt = self.driver.receive(self.timeout)
        if pkt is None:
            self._hold()
            raise SafetyError(f"no joint state from the arm for {self.timeout:g} s (link down or "
                              "controller stopped); zero velocity sent")
        seq, st = pkt
        if self._seq >= 0 and seq > self._seq + 1:
            self.missed_cycles += seq - self._seq - 1
        self._seq = seq
        lim = self.limits
        if not (np.isfinite(st.q).all() and np.isfinite(st.qd).all()):
            self._hold()
            raise SafetyError(f"the arm reported a non-finite joint state at t = {st.t:.3f} s")
        out = (st.q < lim.q_min) | (st.q > lim.q_max)
        if out.any():
            self._hold()
            names = [self.layout.names[i] for i in np.flatnonzero(out)]
            raise SafetyError(f"measured joints {names} outside their position limits at "
                              f"t = {st.t:.3f} s; zero velocity sent")
        self.model.set_state(st)
        return st

    def _hold(self) -> None:
        self.driver.send_velocity(max(self._seq, 0), np.zeros(self.layout.n))

    @property
    def t(self) -> float:
        return self._state.t

    @property
    def dt(self) -> float:
        return self.period

    def state(self) -> JointState:
        return self._state

    def send(self, command: JointCommand) -> F64:
        """Send ``command.qd`` (already through the safety layer); torques are not reported by
        a velocity interface (NaN)."""
        qd = np.asarray(command.qd, dtype=np.float64)
        bad = ~np.isfinite(qd) | (np.abs(qd) > self.limits.qd_max * (1 + 1e-9))
        if qd.shape != (self.layout.n,) or bad.any():
            self._hold()
            raise SafetyError(f"joint velocity command {qd} is not finite or beyond the speed "
                              f"limits {self.limits.qd_max} (did it bypass the safety layer?); "
                              "zero velocity sent")
        self.driver.send_velocity(self._seq, qd)
        self.sent += 1
        return np.full(self.layout.n, np.nan)

    def step(self) -> None:
        """Wait for the arm's next cycle (its state packet)."""
        self._state = self._wait()

    def close(self) -> None:
        """Zero velocity, then release the link."""
        try:
            self._hold()
        finally:
            self.driver.close()


class FakeVelocityArm:
    """A stand-in controller box on 127.0.0.1 speaking the protocol above, in a thread.

    It starts at ``q0`` at rest, sends its state, and answers each command with the next
    state after integrating ``q += q̇_d · period`` (lockstep: the host's pace, so tests run as
    fast as the host computes). Every command beyond ``limits`` (non-finite, a speed over
    ``qd_max``, or one that would carry a joint past ``q_min``/``q_max``) is counted in
    :attr:`violations` and not applied. ``stop_after`` answers: then it falls silent (to test
    the host's watchdog).
    """

    def __init__(self, q0: F64, limits: JointLimits, period: float,
                 stop_after: int | None = None) -> None:
        self.n = len(q0)
        self.q = np.asarray(q0, dtype=np.float64).copy()
        self.qd = np.zeros(self.n)
        self.limits = limits
        self.period = period
        self.t = 0.0
        self.seq = 0
        self.stop_after = stop_after
        self.violations: list[str] = []
        self.commands = 0
        self.last_command = np.zeros(self.n)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.host: tuple[str, int] | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    @property
    def address(self) -> tuple[str, int]:
        host, port = self.sock.getsockname()[:2]
        return str(host), int(port)

    def connect(self, host: tuple[str, int]) -> None:
        """Start serving the host at ``host``: send the first state, answer commands."""
        self.host = host
        self._send_state()
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()

    def _send_state(self) -> None:
        assert self.host is not None
        self.sock.sendto(pack_state(self.seq, self.t, self.q, self.qd), self.host)

    def _check(self, qd: F64) -> str:
        lim = self.limits
        if not np.isfinite(qd).all():
            return f"non-finite command {qd}"
        over = np.abs(qd) > lim.qd_max * (1 + 1e-9)
        if over.any():
            return f"speed beyond qd_max at joints {np.flatnonzero(over).tolist()}: {qd}"
        nxt = self.q + qd * self.period
        past = (nxt < lim.q_min) | (nxt > lim.q_max)
        if past.any():
            return f"command carries joints {np.flatnonzero(past).tolist()} past their limits"
        return ""

    def _serve(self) -> None:
        self.sock.settimeout(0.05)
        while True:
            try:
                data = self.sock.recv(65536)
            except TimeoutError:
                if self._stop.is_set():  # stop once nothing is left to read: a command sent
                    return  # before close() (the robot's last stop) is still obeyed
                continue
            except OSError:
                return
            cmd = unpack_command(data, self.n)
            if cmd is None:
                continue
            seq, qd = cmd
            self.commands += 1
            self.last_command = qd
            why = self._check(qd)
            if why:
                self.violations.append(f"t = {self.t:.3f} s: {why}")
                qd = np.zeros(self.n)
            if seq != self.seq:  # an extra command for a cycle already answered (e.g. a stop)
                self.qd = qd
                continue
            if self.stop_after is not None and self.seq >= self.stop_after:
                continue
            self.qd = qd
            self.q = self.q + qd * self.period
            self.t += self.period
            self.seq += 1
            self._send_state()

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
        self.sock.close()
