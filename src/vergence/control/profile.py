"""Named gain profiles (``control.profile``): the controller gains as one named choice.

The seeds print no controller gains. ``"default"`` is the set this project chose before the
gains were identified (hand ``K_Pp = 4 s⁻¹``, ``K_Vp = 0.3``, orientation 4 / 0.1, eye
``K_P = 8 s⁻¹`` with a 3 rad/s limit); ``"identified"`` replaces the hand's position gain by
the one fitted to seed 000 Fig. 10 — the hand tracking error ``Δz ≈ 100 mm`` at
``ω = 0.618 rad/s`` (seed 000 eq. 15) — by ``benchmarks/identify_gains.py``
(:func:`vergence.analysis.identify.identify_gain` over oracle runs): ``K_Pp = 0.517 s⁻¹``,
every other gain held. A profile fills in only the gains a config leaves out, so an explicit
``kp_pos`` still wins.
"""

from __future__ import annotations

from typing import Literal

Profile = Literal["default", "identified"]

#: seed 000 Fig. 10 fit (benchmarks/identify_gains.py): K_Pp giving Δz = 100 mm at ω = 0.618
IDENTIFIED_KP_POS = 0.517

PROFILES: dict[str, dict[str, float]] = {
    "default": {"kp_pos": 4.0, "kv_pos": 0.3, "kp_ori": 4.0, "kv_ori": 0.1,
                "eye_kp": 8.0, "eye_kd": 0.0, "eye_qd_max": 3.0},
    "identified": {"kp_pos": IDENTIFIED_KP_POS, "kv_pos": 0.3, "kp_ori": 4.0, "kv_ori": 0.1,
                   "eye_kp": 8.0, "eye_kd": 0.0, "eye_qd_max": 3.0},
}


def apply_profile(data: dict[str, object]) -> dict[str, object]:
    """A ``[control]`` table with the named profile's gains filled in where the table has none
    (unknown profile names are left for the config's validation to report)."""
    name = data.get("profile", "default")
    gains = PROFILES.get(name) if isinstance(name, str) else None
    if gains is None:
        return data
    out = dict(data)
    for k, v in gains.items():
        out.setdefault(k, v)
    return out
