"""``summary.json``: the reproduction report's key figures as one flat JSON object.

Every report section puts the figures a reader (or another program: CI dashboards, the
fidelity checks) would quote into a :class:`Summary` under dotted keys, e.g.
``longitudinal.w0.628.eye_vergence.ga_err_rms_mm`` or ``lateral.fixed_lost_rad_s``. The keys
are flat (no nesting), lower-case words joined by dots, and every value is a number, a bool,
a string or ``null`` (a figure that could not be measured, e.g. no loss of sight on the ω grid).
A value is only ever computed from the run files, in the same code that writes the report's
tables, so the two cannot disagree.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

from vergence.errors import VergenceError

#: dotted, lower-case key: ``study.part.figure`` (digits and '.' inside a part, e.g. w0.628,
#: are allowed; parts are separated by '.'). A part after the first may hold a capital where
#: a paper's symbol is one (``patient.rotating.T30.fitness_mean``: seed 003's period T).
KEY = re.compile(r"^[a-z][a-z0-9_]*(\.[a-zA-Z0-9_]+)+$")

Value = float | int | bool | str | None


class Summary:
    """Collects ``key -> value``; each key may be set once."""

    def __init__(self) -> None:
        self._d: dict[str, Value] = {}

    def put(self, key: str, value: Value) -> None:
        """Set one figure. Non-finite floats become ``null``; a repeated key is an error."""
        if not KEY.match(key):
            raise VergenceError(f"summary key {key!r} is not a dotted lower-case name "
                                "like 'study.part.figure'")
        if key in self._d:
            raise VergenceError(f"summary key {key!r} set twice")
        if isinstance(value, float) and not math.isfinite(value):
            value = None
        elif not isinstance(value, float | int | bool | str) and value is not None:
            value = float(value)  # numpy scalars
            if not math.isfinite(value):
                value = None
        self._d[key] = value

    def as_dict(self) -> dict[str, Value]:
        return dict(sorted(self._d.items()))

    def write(self, path: str | Path) -> Path:
        p = Path(path)
        p.write_text(json.dumps(self.as_dict(), indent=1) + "\n", encoding="utf-8")
        return p
