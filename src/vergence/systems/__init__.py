"""Systems: each module builds one robot + head + target + tracker + controller set-up.

A run config picks one with ``system = "<name>"`` (default ``"pa10"``). A system module
defines

* ``ROBOT``: its :class:`~vergence.sim.scene.RobotModel` (MJCF asset, joint groups, speed
  limits, end-effector, stereo reference, cameras, base, model edits), and
* ``build(cfg, tracker=None) -> System``: everything one run needs
  (:class:`~vergence.systems.base.System`).

Adding a system is one new module and one line in :data:`SYSTEMS`; the loop, safety layer,
recorder and CLI do not change.
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING, Protocol, cast

from vergence.errors import ConfigError

if TYPE_CHECKING:
    from vergence.config import RunConfig
    from vergence.sim.scene import RobotModel
    from vergence.systems.base import System
    from vergence.vision.tracker import PoseTracker

#: system name -> module that builds it
SYSTEMS: dict[str, str] = {
    "pa10": "vergence.systems.pa10",
    "humanoid": "vergence.systems.humanoid",
    "patient": "vergence.systems.patient",
}
DEFAULT_SYSTEM = "pa10"


class SystemModule(Protocol):
    ROBOT: RobotModel

    def build(self, cfg: RunConfig, tracker: PoseTracker | None = None) -> System:
        ...


def check_name(name: str) -> str:
    """``name`` if it is a known system, else a :class:`ConfigError` listing the known ones."""
    if name not in SYSTEMS:
        raise ConfigError(f"unknown system {name!r}; known systems: {', '.join(sorted(SYSTEMS))}")
    return name


def system_module(name: str = DEFAULT_SYSTEM) -> SystemModule:
    return cast("SystemModule", import_module(SYSTEMS[check_name(name)]))


def robot_model(name: str = DEFAULT_SYSTEM) -> RobotModel:
    """The robot model of system ``name``."""
    return system_module(name).ROBOT


def build_system(cfg: RunConfig, tracker: PoseTracker | None = None) -> System:
    """Build the system ``cfg.system`` for one run (``tracker`` replaces the configured one)."""
    return system_module(cfg.system).build(cfg, tracker)
