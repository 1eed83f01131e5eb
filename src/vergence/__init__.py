"""vergence: hand & eye-vergence stereo visual servoing.

A Mitsubishi PA-10 7-DoF arm carrying a 3-DoF pan/tilt stereo head tracks a
red/green/blue 3-ball marker; its pose is estimated from both camera images by a
real-time multi-step genetic algorithm (RM-GA) and fed to a hand PBVS outer loop
and an eye-vergence inner loop. Units are SI throughout (metres, radians,
seconds) unless a name says otherwise (``_mm``, ``_deg``).
"""

__version__ = "0.1.0"

from vergence.gl import choose_backend as _choose_backend

_choose_backend()
