"""Seed 002 Sect. IV along today's closed loop: eq. 28's V from the run files, checked
non-increasing where the proof's assumptions hold (eq. 35), for a static target (the marker
100 mm off the desired relation at the start) and a lateral one.

Prints, per run and per group of eq. 28 (hand: position + orientation; cameras; all), the
samples the proof covers and the share of steps on which V did not grow; writes
``docs/figures/lyapunov_static.png``.

    python benchmarks/lyapunov_check.py        # ~30 s on 2 cores
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from vergence.analysis.lyapunov import GROUPS, from_run, group_V
from vergence.config import config_from_dict
from vergence.record import RunFile
from vergence.runner import run_config

RUNS = {
    "static, eye-vergence, velocity PI": {},
    "static, eye-vergence, computed torque": {"robot": {"servo": "computed_torque"}},
    "static, fixed head": {"robot": {"head": "fixed"}},
    "static, seed 002's law (acceleration level), computed torque": {
        "robot": {"servo": "computed_torque"}, "control": {"law": "seed002"}},
    "lateral ω = 1.5, eye-vergence": {"target": {"trajectory": "lateral", "amplitude": 0.2, "omega": 1.5}},
}


def main() -> None:
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.4))
    with tempfile.TemporaryDirectory() as d:
        for i, (name, extra) in enumerate(RUNS.items()):
            cfg = config_from_dict({"name": name, "run": {"duration": 3.0, "render": False},
                                    "record": {"every": 2, "save_frames": False}, **extra})
            p = Path(d) / f"r{i}.h5"
            run_config(cfg, p)
            rf = RunFile(p)
            terms, masks, checks = from_run(rf)
            print(name)
            for g, c in checks.items():
                print(f"  {g:8s} covered {100 * masks[g].mean():5.1f} % of samples, {c.n_steps:4d} steps, "
                      f"V non-increasing on {100 * c.nonincreasing_fraction:5.1f} %, largest rise "
                      f"{100 * c.max_rel_increase:+.2f} %, V {c.V_first:.3g} → {c.V_last:.3g}")
            if i == 0:
                for ax, g in zip(axes, GROUPS, strict=True):
                    V = group_V(terms, g)
                    ax.semilogy(terms.t, V, "k-", lw=1, label=f"V ({g} terms of eq. 28)")
                    ax.semilogy(terms.t[masks[g]], V[masks[g]], "C2.", ms=2, label="proof's assumptions hold")
                    ax.set_title(f"{name}: {g}", fontsize=9)
                    ax.set_xlabel("t [s]")
                    ax.grid(alpha=0.3, which="both")
                    ax.legend(fontsize=7)
    fig.tight_layout()
    out = Path("docs/figures/lyapunov_static.png")
    fig.savefig(out, dpi=80)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
