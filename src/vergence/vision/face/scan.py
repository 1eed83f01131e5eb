"""A deterministic whole-image scan with the face model's own fitness (eq. 18): where a
random population cannot be trusted to find the face.

Diagnosis (``benchmarks/face_recorded.py --model learned --seed N --csv``, docs/patient.md):
on the recorded video the learned layout's landscape has, besides the face, two aliases of
nearly the same fitness — the lower half of the face at 0.6 times its size, turned 35°
(0.546 against the face's 0.541 on frame 0, falling to 0.45-0.50 a few frames later), and
the whole head at 1.7 times the size (0.52-0.57 against 0.55-0.57). Which one the tracker
ends on was decided by the GA's random numbers: the tracking window spanned the whole view
(so the GA jumped to whichever peak it happened to sample), and the whole-window re-search
was a second random GA of two populations that missed the face even when it was fitter by
0.05-0.1. Five of ten GA seeds ended on an alias for 30-60 frames.

The scan removes the chance from the global part: the model is evaluated on a fixed grid of
image centres, face widths and rolls (with a coarser copy of the model's points, the
template read every ``stride``-th row and column, on the blur level matched to that
spacing), the best ``keep`` mutually distinct grid poses are polished on the full model by
a shrinking 3^4 pattern search over (u, v, log width, roll), and the polished poses are
returned fittest first. Same frame, same result, whatever the seed. The tracker
(:class:`~vergence.vision.face.tracker.FaceTracker`, ``scan``) uses it for the first lock,
for a periodic look over the whole image and while the face is lost; the GA tracks in a
small window around the face between (temporal consistency: a peak elsewhere must beat the
tracked face by ``margin`` on a scan to take over).

The grid's settings (:class:`ScanSettings`: centre step 0.1 of the face width, widths 1.12
times apart, rolls every 12° within the window's roll range, 6 peaks polished) were set
before any video was scanned and not tuned on any video's scores. Measured afterwards on the
astronaut photo's face (the peak polished from the cascade's box, then F relative to it):
sideways F is at 0.72-0.84 at ±0.1 W and 0.46-0.54 at ±0.2 W, but vertically it falls to
0.4-0.6 at ±0.05 W and 0-0.33 at ±0.1 W; at 1.12 times the size 0.77, at ±12° roll
0.78-0.80. So the grid samples the peak well in size, roll and across, and coarsely up and
down (a grid point within ±0.05 W of the face's height keeps 0.4-0.6 of its F there, on the
coarse template): a face can lose the coarse pass to an alias that the grid happens to hit
squarely, which the 6 polished peaks make unlikely, not impossible.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vergence.vision.camera import CameraIntrinsics

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class ScanSettings:
    """The scan's grid (see the module docstring)."""

    step: float = 0.1
    """Centre step, in face widths."""
    ratio: float = 1.12
    """Ratio of successive face widths."""
    roll_step_deg: float = 12.0
    """Roll step; rolls 0, ±step, ±2 step ... within the roll range."""
    stride: int = 2
    """The coarse pass reads every ``stride``-th row and column of the template."""
    keep: int = 6
    """Distinct coarse peaks polished on the full model."""
    levels: int = 3
    """Polishing levels (the pattern's steps halve from one to the next)."""
    distinct: float = 0.3
    """Two coarse peaks are the same hypothesis when their centres are closer than this
    many face widths and their widths within ``1 / ratio²`` of each other."""
    in_view: float = 0.75
    """Grid centres keep this share of the face box inside the image."""
    interior: bool = False
    """Return only peaks whose climb in scale (and roll) stays inside the priors
    (:func:`climbs_out`), and with it, in the tracker, call a tracked pose on such a slope
    invalid and give it no claim against the scan: a peak whose fitness still rises toward
    the prior's edge is the slope of a pattern smaller (or larger) than a face can be here,
    also where the polishing stopped short of the edge. Off by default (the edge rule only,
    as measured before), a measured negative result: on the astronaut video it moves the
    hair takeover from frame 14 to frame 29, but the hair and inner-face peaks there are
    maxima inside the prior, and over the whole video it is no better; on the recorded
    video it calls the face invalid where a part of it, smaller than the prior allows, is
    fitter within ±25 % of its size (GA seeds 3 and 8: 57 and 59 % against 99 %;
    docs/patient.md, "The astronaut video, looked at again")."""

    def problems(self) -> list[str]:
        bad = []
        if not 0.0 < self.step <= 0.5:
            bad.append(f"scan step must be in (0, 0.5] face widths, got {self.step}")
        if not self.ratio > 1.0:
            bad.append(f"scan ratio must be > 1, got {self.ratio}")
        if not self.roll_step_deg > 0:
            bad.append(f"scan roll step must be > 0, got {self.roll_step_deg}")
        if self.stride < 1 or self.keep < 1 or self.levels < 0:
            bad.append("scan stride and keep must be >= 1, levels >= 0")
        return bad


def image_poses(cam: CameraIntrinsics, width_m: float, uvwr: F64) -> F64:
    """(n, 7) poses (x, y, z, qw, qx, qy, qz in the camera frame) of faces of metric width
    ``width_m`` whose model box is centred at pixel (u, v), ``w`` px wide, rolled ``r`` rad
    about the viewing axis: rows of ``uvwr`` (n, 4)."""
    u, v, w, r = (uvwr[:, k] for k in range(4))
    z = width_m * cam.fx / w
    out = np.zeros((len(uvwr), 7))
    out[:, 0] = (u - cam.cx) * z / cam.fx
    out[:, 1] = (v - cam.cy) * z / cam.fy
    out[:, 2] = z
    out[:, 3] = np.cos(r / 2)
    out[:, 6] = np.sin(r / 2)
    return out


def _coarse(model: Any, ctx: Any, stride: int) -> tuple[Any, Any]:
    """The model and context with the template read every ``stride``-th row and column (the
    same planes; the points' spacing, hence the blur level, ``stride`` times coarser), where
    the model has such a template (the learned and mean-face layouts); else themselves."""
    layout = getattr(model, "layout", None)
    if stride <= 1 or layout is None or not hasattr(layout, "stride") or not hasattr(ctx, "pts"):
        return model, ctx
    m = replace(model, layout=replace(layout, stride=stride))
    pts, w, sg = m._signed(ctx.inner, ctx.inner_w, ctx.outer, ctx.outer_w)
    return m, replace(ctx, pts=pts, w=w, sign=sg)


def scan(
    model: Any,
    ctx: Any,
    cam: CameraIntrinsics,
    *,
    z_range: tuple[float, float],
    roll_max: float,
    settings: ScanSettings | None = None,
) -> list[tuple[float, F64]]:
    """Scan one prepared frame (``ctx`` of ``model``, seen by ``cam``) for faces at depths
    ``z_range`` (m) and rolls within ±``roll_max`` (rad); returns (fitness, pose (7,))
    of up to ``keep`` distinct polished peaks, fittest first, less those that end on the
    prior's edge (:func:`on_prior_edge`) and, with ``settings.interior``, those on a slope
    that climbs out of the priors (:func:`climbs_out`); empty when nothing scores."""
    s = settings or ScanSettings()
    width_m = float(model.width_m)
    w_lo = width_m * cam.fx / z_range[1]
    w_hi = width_m * cam.fx / z_range[0]
    n_w = max(1, math.ceil(math.log(w_hi / w_lo) / math.log(s.ratio)) + 1)
    widths = w_lo * (w_hi / w_lo) ** (np.arange(n_w) / max(n_w - 1, 1))
    k = int(roll_max / math.radians(s.roll_step_deg) + 1e-9)
    rolls = math.radians(s.roll_step_deg) * np.arange(-k, k + 1)
    grid = []
    margin = 0.5 - s.in_view / 2  # how far (in widths) the centre may be from the border inside
    for w in widths:
        step = max(1.0, s.step * w)
        us = np.arange(margin * w, cam.width - margin * w + 1e-9, step)
        vs = np.arange(margin * w, cam.height - margin * w + 1e-9, step)
        if not len(us) or not len(vs):
            continue
        U, V, R = np.meshgrid(us, vs, rolls, indexing="ij")
        grid.append(np.column_stack([U.ravel(), V.ravel(), np.full(U.size, w), R.ravel()]))
    if not grid:
        return []
    G = np.vstack(grid)
    cm, cctx = _coarse(model, ctx, s.stride)
    F = np.empty(len(G))
    cm.evaluate(cctx, np.ascontiguousarray(image_poses(cam, width_m, G)), F)
    order = np.argsort(-F, kind="stable")
    picked: list[F64] = []
    lr = math.log(s.ratio) * 2
    for i in order:
        if F[i] <= 0 or len(picked) >= s.keep:
            break
        g = G[i]
        if all(
            math.hypot(g[0] - p[0], g[1] - p[1]) > s.distinct * max(g[2], p[2])
            or abs(math.log(g[2] / p[2])) > lr
            for p in picked
        ):
            picked.append(g)
    if not picked:
        return []
    f, poses = polish(model, ctx, image_poses(cam, width_m, np.array(picked)), step=0.5 * s.step,
                      ratio=math.sqrt(s.ratio), roll_step=0.5 * math.radians(s.roll_step_deg),
                      levels=s.levels, z_range=z_range, roll_max=roll_max)
    out = np.array([f[i] > 0 and not on_prior_edge(poses[i], z_range, roll_max) for i in range(len(f))])
    if s.interior and out.any():
        idx = np.flatnonzero(out)
        out[idx[climbs_out(model, ctx, poses[idx], z_range=z_range, ratio=math.sqrt(s.ratio),
                           step=0.5 * s.step, roll_step=0.5 * math.radians(s.roll_step_deg),
                           roll_max=roll_max)]] = False
    order = np.argsort(-f, kind="stable")
    return [(float(f[i]), poses[i]) for i in order if out[i]]


def climbs_out(
    model: Any, ctx: Any, poses: F64, *, z_range: tuple[float, float], ratio: float, step: float,
    roll_step: float, roll_max: float, reach: int = 4, frac: float = 0.02, max_steps: int = 40,
) -> NDArray[np.bool_]:
    """Whether each pose (rows of ``poses`` (n, 7), facing the camera: a yaw in the pose is
    not kept, since :func:`polish` re-polishes centre and roll only) is on a slope that
    leaves the priors: from the pose, climb the model's fitness *without* the depth cut and
    the roll limit, in scale: to the fittest of the sizes ``ratio**±1 .. ratio**±reach``
    times its own (each size's centre and roll re-polished, :func:`polish` with the depth
    held and the roll free), until none is fitter; True where the climb ends outside
    ``z_range`` or the roll range ±``roll_max`` (or within ``frac`` of their edges). With
    the scan's ``ratio`` (the square root of the grid's) and ``reach`` 4: "fitter within
    ±25 % in size", the span the scan calls one hypothesis (two coarse peaks whose widths
    are within the grid ratio squared are the same one). The fitness over size wobbles by
    0.005-0.01 between neighbouring sizes and has plateaus (the hair on the astronaut
    video: within 0.005 from 52 to 58 px, rising to 0.62 at 47 px, outside the prior), so a
    test of the next size only takes such a wobble on a rising slope for a maximum.

    The depth window cuts the fitness to 0 outside, so a pattern whose fitness grows toward
    a smaller (or larger) size than a face can have keeps a peak on the window's edge — or,
    where the polishing ran out of steps, just inside it, which the edge rule
    (:func:`on_prior_edge`) misses. A face the prior describes is a maximum in scale
    strictly inside the window; that is what this asks (the RM-GA's rule, never valid on
    the search window's edge, taken to the peak the estimate climbed)."""
    from dataclasses import is_dataclass

    P = np.asarray(poses, dtype=np.float64).reshape(-1, 7)
    if not len(P):
        return np.zeros(0, dtype=bool)
    free = model
    if is_dataclass(model) and not isinstance(model, type) and hasattr(model, "z_range"):
        free = replace(model, z_range=None)
    wide = (1e-3, 1e3)

    free_roll = 0.5 * math.pi if roll_max > 0 else 0.0

    def held(p: F64) -> tuple[F64, F64]:  # centre and roll polished at each row's depth
        return polish(free, ctx, p, step=step, ratio=1.0, roll_step=roll_step, levels=2,
                      z_range=wide, roll_max=free_roll)

    def outside(p: F64) -> bool:
        return on_prior_edge(p, z_range, roll_max, frac) or not lo < p[2] < hi

    lo, hi = z_range[0] * (1 + frac), z_range[1] / (1 + frac)
    f_cur, cur = held(P)
    out = np.array([outside(p) for p in cur])
    active = ~out
    shifts = [ratio ** j for j in range(-reach, reach + 1) if j]
    for _ in range(max_steps):
        idx = np.flatnonzero(active)
        if not len(idx):
            break
        tried = []
        for k in shifts:  # k > 1: farther along the line of sight, a smaller face in the same place
            q = cur[idx].copy()
            q[:, :3] *= k
            tried.append(held(q))
        F = np.stack([f for f, _ in tried])  # (shifts, rows)
        for j, i in enumerate(idx):
            b = int(np.argmax(F[:, j]))
            if F[b, j] <= f_cur[i]:
                active[i] = False  # the fittest within ratio**±reach in scale
                continue
            f_cur[i], cur[i] = F[b, j], tried[b][1][j]
            if outside(cur[i]):
                out[i], active[i] = True, False
    return out


def on_prior_edge(pose: F64, z_range: tuple[float, float], roll_max: float, frac: float = 0.02) -> bool:
    """Whether a pose sits at the edge of the depth prior (within ``frac`` of the nearest or
    farthest depth) or of the roll range: the fitness is cut there, so the peak it climbed
    lies outside — a pattern smaller or larger than a face can be here, or turned further
    than one is searched (the RM-GA's rule: never valid on the search window's edge)."""
    z = float(pose[2])
    roll = abs(2.0 * math.atan2(float(pose[6]), float(pose[3])))
    return bool(z >= z_range[1] / (1 + frac) or z <= z_range[0] * (1 + frac)
                or (roll_max > 0 and roll >= roll_max * (1 - frac)))


def polish(
    model: Any, ctx: Any, poses: F64, *, step: float, ratio: float, roll_step: float,
    levels: int, z_range: tuple[float, float], roll_max: float,
) -> tuple[F64, F64]:
    """Polish each upright-or-rolled pose (rows of ``poses`` (n, 7), facing the camera: a
    rotation about the viewing axis only) on the full model by a shrinking 3^4 pattern
    search over (x, y, log z, roll): per level, the best of the 81 poses around it (steps:
    ``step`` face widths sideways — at any depth a face width is the model's ``width_m`` —,
    a factor ``ratio`` in depth, ``roll_step`` rad; all halving per level), all rows in one
    evaluation per level; depth and roll kept within (0.5 % inside) ``z_range`` and
    ±``roll_max``. Returns (fitness (n,), poses (n, 7))."""
    width_m = float(model.width_m)
    z_lo, z_hi = z_range[0] * 1.005, z_range[1] / 1.005
    d = np.array([-1.0, 0.0, 1.0])
    D = np.array(np.meshgrid(d, d, d, d, indexing="ij")).reshape(4, -1).T  # (81, 4)
    P = np.asarray(poses, dtype=np.float64).reshape(-1, 7)
    # (x, y, z, roll) of each row
    cur = np.column_stack([P[:, 0], P[:, 1], np.clip(P[:, 2], z_lo, z_hi),
                           np.clip(2.0 * np.arctan2(P[:, 6], P[:, 3]), -roll_max, roll_max)])
    n = len(cur)

    def to_poses(c: F64) -> F64:
        out = np.zeros((len(c), 7))
        out[:, :3] = c[:, :3]
        out[:, 3] = np.cos(c[:, 3] / 2)
        out[:, 6] = np.sin(c[:, 3] / 2)
        return out

    f_cur = np.empty(n)
    model.evaluate(ctx, np.ascontiguousarray(to_poses(cur)), f_cur)
    st = np.array([step * width_m, step * width_m, math.log(ratio), roll_step])
    for _ in range(levels):
        off = np.tile(D * st, (n, 1))
        cand = np.repeat(cur, len(D), axis=0)
        # sideways in face widths at the candidate's depth; the depth moved about the camera
        # along the line of sight, so the face keeps its place in the image
        k = np.exp(off[:, 2])
        cand[:, :3] *= k[:, None]
        cand[:, 2] = np.clip(cand[:, 2], z_lo, z_hi)
        cand[:, 0] += off[:, 0]
        cand[:, 1] += off[:, 1]
        cand[:, 3] = np.clip(cand[:, 3] + off[:, 3], -roll_max, roll_max)
        flat = np.empty(len(cand))
        model.evaluate(ctx, np.ascontiguousarray(to_poses(cand)), flat)
        f = flat.reshape(n, len(D))
        best = np.argmax(f, axis=1)
        for i in range(n):
            if f[i, best[i]] > f_cur[i]:
                f_cur[i] = f[i, best[i]]
                cur[i] = cand[i * len(D) + best[i]]
        st = st / 2
    return f_cur, to_poses(cur)
