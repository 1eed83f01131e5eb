"""Report section ``longitudinal_eyes``: does the eye-vergence head's advantage through a real
lens survive open-loop eye motors (seed 000 Sect. 3.2)?

Seed 001 Sect. 4.3 credits eye-vergence with a GA error far below the fixed cameras' because
the target stays at the image centre, where the lens hardly distorts. The same head's motors
are open loop (seed 000 Sect. 3.2: "the accurate camera angle cannot be got"), so its rig is
only as good as the integrated commands. This section puts the eye-vergence head through the
lens study's lens with its motors open loop (:mod:`vergence.sim.open_loop_eyes`) at the grades
of :data:`~vergence.experiments.studies.EYE_CASES`, beside the lens study's fixed head and
eye-vergence head with read-back angles when those runs are in the same folder.
"""

from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from vergence.analysis.fidelity import _f, _table, depth_scores, t0_of
from vergence.analysis.summary import Summary
from vergence.errors import RunFileError
from vergence.experiments.execute import job_path
from vergence.experiments.studies import EYE_CASES, Job, heading
from vergence.record import RunFile

DPI = 80
#: the lens study's runs shown beside, by label: (study key prefix, head)
_BESIDE = {"fixed (lens study)": "lens_pinhole_fixed", "eye, angles read back (lens study)":
           "lens_pinhole_eye_vergence"}


def _scores(rf: RunFile, omega: float) -> dict[str, float]:
    """GA error along depth after half a period (as the lens study), bias, hand error, and the
    head's true − believed angle RMS (mrad, worst joint; NaN where the run has none)."""
    dur = float(tomllib.loads(rf.config_toml)["run"]["duration"])
    r = depth_scores(rf, t0_of(dur, omega, 0.5))
    ang = json.loads(str(rf.attrs.get("outcome", "{}"))).get("eye_open_loop", {})
    rms = ang.get("rms_rad")
    r["angle_mrad"] = max(rms) * 1e3 if rms else math.nan
    return r


def _beside(runs: Path, omega: float) -> dict[str, dict[str, float]]:
    """The lens study's fixed and read-back eye-vergence runs at ``omega``, where present."""
    out = {}
    for label, prefix in _BESIDE.items():
        p = job_path(runs, Job("longitudinal_lens", f"{prefix}_w{omega:.3f}", {}))
        try:
            out[label] = _scores(RunFile(p), omega)
        except (RunFileError, OSError, KeyError, ValueError):
            continue
    return out


def eyes_section(runs: Path, jobs: list[Job], out: Path, summary: Summary) -> str:
    """``longitudinal_eyes``. Keys: ``longitudinal.eyes.w<ω>.<case>.ga_err_rms_mm``,
    ``.bias_mm``, ``.angle_err_rms_mrad``; ``longitudinal.eyes.<case>.eye_err_rms_mm`` (worst
    ω) and ``longitudinal.eyes.<case>.min_ratio`` (smallest fixed / open-loop eye ratio over
    ω, where the lens study's fixed runs are beside)."""
    items = [j for j in jobs if j.study == "longitudinal_eyes"]
    if not items:
        return ""
    res: dict[tuple[str, float], dict[str, float]] = {}
    for j in items:
        case = j.key.split("_")[1]
        res[(case, j.omega)] = _scores(RunFile(job_path(runs, j)), j.omega)
    omegas = sorted({w for _, w in res}, reverse=True)
    cases = [c for c in EYE_CASES if any((c, w) in res for w in omegas)]
    beside = {w: _beside(runs, w) for w in omegas}
    fixed_label = next(iter(_BESIDE))
    rows: list[list[str]] = []
    for w in omegas:
        for label, r in beside[w].items():
            rows.append([f"{w:.3f}", label, "—", _f(r["rms"]), _f(r["bias"]), _f(r["hand"]), "—",
                         _f(100 * r["valid"], 0)])
        for c in cases:
            if (c, w) not in res:
                continue
            r = res[(c, w)]
            sigma, noise = EYE_CASES[c]
            key = f"longitudinal.eyes.w{w:.3f}.{c}"
            summary.put(f"{key}.ga_err_rms_mm", r["rms"])
            summary.put(f"{key}.bias_mm", r["bias"])
            summary.put(f"{key}.angle_err_rms_mrad", r["angle_mrad"])
            rows.append([f"{w:.3f}", f"eye, open loop: {c}", f"{100 * sigma:g} % / {1e3 * noise:g}",
                         _f(r["rms"]), _f(r["bias"]), _f(r["hand"]), _f(r["angle_mrad"], 2),
                         _f(100 * r["valid"], 0)])
    verdicts = []
    for c in cases:
        worst = max(res[(c, w)]["rms"] for w in omegas if (c, w) in res)
        summary.put(f"longitudinal.eyes.{c}.eye_err_rms_mm", worst)
        ratios = [beside[w][fixed_label]["rms"] / res[(c, w)]["rms"] for w in omegas
                  if (c, w) in res and fixed_label in beside[w]]
        lo = min(ratios) if ratios else math.nan
        summary.put(f"longitudinal.eyes.{c}.min_ratio", lo if ratios else None)
        verdicts.append(f"*{c}*: worst {worst:.1f} mm" + (
            f", fixed / open-loop eye ≥ {lo:.1f}x at every ω" if ratios else ""))
    fig = "longitudinal_eyes.png"
    _figure(res, beside, omegas, cases, out / fig)
    k1 = tomllib.loads(RunFile(job_path(runs, items[0])).config_toml)["camera"]["dist"][0]
    md = [
        heading('longitudinal_eyes'),
        "",
        "Seed 000 Sect. 3.2: the camera motors are open loop, \"controlled to rotate a certain "
        "degree without getting the actual angle during the rotation, which makes the accurate "
        "camera angle cannot be got\", the commands \"input in every 33 ms limited to a certain "
        "value\". Here the eye-vergence head of the lens study (true lens k1 = "
        f"{k1:g}, pinhole tracker, seeds' F >= 0.1 rule) runs that way (`camera.eye_open_loop`, "
        "`vergence.sim.open_loop_eyes`): the eye loop and the tracker's rig know the head "
        "angles only as the sum of the commanded increments (≤ `eye_step_limit_rad` per frame), "
        "and each motor runs an increment with a step-size error (σ per motor, drawn once per "
        "run) plus step noise (rad per increment). *lag*: no error, the believed angle only "
        "runs ahead of the joint while it turns (what the seed states); *gear*: each motor's "
        "step size off by a 2 % σ draw; *slip*: that plus 0.3 mrad of random error per "
        "increment (lost or extra micro-steps). The seeds print no figure for their motors. "
        "Columns as the lens study's; *angle err* = RMS over frames of true − believed angle, "
        "worst of the three joints.",
        "",
        _table(["ω rad/s", "head", "step err / noise mrad", "GA err RMS mm", "bias mm",
                "hand err RMS mm", "angle err mrad", "valid %"], rows),
        "",
        f"![open-loop eyes]({fig})",
        "",
        "**Ours:** " + "; ".join(verdicts) + ". A step-size error (*gear*) errs by a fixed "
        "fraction of the net rotation (here mostly the eyes' convergence onto the target at the "
        "start), so its bias hardly depends on ω; step noise (*slip*) adds a random walk that "
        "grows with the run's length (the runs at low ω are longer); the fixed head commands "
        "no increment and is not affected. Whether the seeds' eye-vergence advantage "
        "holds on a real head therefore depends on its motors: the *lag* rows test the seed's "
        "own statement, the *gear* and *slip* rows what stepping errors cost.",
        "",
    ]
    return "\n".join(md)


def _figure(res: dict[tuple[str, float], dict[str, float]],
            beside: dict[float, dict[str, dict[str, float]]], omegas: list[float],
            cases: list[str], path: Path) -> None:
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.0))
    for i, label in enumerate(_BESIDE):
        w = [x for x in omegas if label in beside[x]]
        if w:
            ax[0].plot(w, [beside[x][label]["rms"] for x in w], color=("C3", "C0")[i], marker="o",
                       ls="-", label=label)
    for i, c in enumerate(cases):
        w = [x for x in omegas if (c, x) in res]
        col = ("C2", "C1", "C4")[i % 3]
        ax[0].plot(w, [res[(c, x)]["rms"] for x in w], color=col, marker="s", ls="--",
                   label=f"eye, open loop: {c}")
        ax[1].plot(w, [res[(c, x)]["angle_mrad"] for x in w], color=col, marker="s", ls="--", label=c)
    ax[0].set_title("GA error RMS along depth [mm]", fontsize=9)
    ax[1].set_title("head angle error, true − believed [mrad RMS]", fontsize=9)
    ax[1].set_yscale("log")
    for a in ax:
        a.set_xlabel("ω [rad/s]")
        a.grid(alpha=0.3)
        a.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
