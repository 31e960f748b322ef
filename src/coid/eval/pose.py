"""Relative-pose errors as the registration literature reports them: RRE, RTE, success rates.

For every pair whose ground truth defines a pose, a method's ``relative_pose`` is compared with
the pose fit on the true correspondences, in the plane the method estimates in:

- bird's-eye a -> b (no GNSS): the least-squares rigid fit (Kabsch);
- world x-y correction (GNSS): the mean translation b - a of the true pairs, with no rotation.
  The two GNSS yaw errors (0.2 deg each in CAD) are smaller than what a rigid fit on 3-12
  detected positions can resolve (``cbm``'s, on its consensus set, turns a median 0.66 deg on
  runs 069-083, nearly all of it the detections' noise), which every translation-only
  correction (``coid``, ``gnss-consensus``) would then carry as its RRE. A method that also
  corrects yaw (``cbm``) is charged with the yaw it adds (model card ``checkpoints/pose.md``).

The errors:

- RRE: the angle of R_est R_true^T, degrees in [0, 180];
- RTE: metres between vehicle a's camera moved by the one pose and by the other; in the
  bird's-eye frame a's camera is the origin, so this is |t_est - t_true|; in the world frame the
  correction is applied at a's (GNSS) camera position, so that a small yaw about the map's far
  origin does not pass for a translation error;
- success at (1 m, 1 deg), (2 m, 2 deg), (3 m, 3 deg): both errors within the bounds (<=), and
  each bound alone.

The truth is either the fit above (``--pose-truth fit``, the default) or, where the data has the
sensors' noise-free poses (``clean_pose``, simulated data), the relative pose those give
(``--pose-truth clean``: a -> b from the two cameras' clean poses; with GNSS, the correction that
takes a's GNSS-placed world points onto b's). The fit is exactly the estimate wherever that was
refit on exactly the true pairs, so only the clean truth can say whether a spread is too narrow.
Either way the spread's cover is reported: per axis, the share of pairs whose |error| (at the
RTE's reference point; yaw in degrees) lies within ``t_std`` and ``yaw_std_deg``.

A truth needs ``MIN_TRUE`` (2) true correspondences (the clean one too, so that both truths
judge the same pairs); pairs with fewer are left out of every pose
figure and counted (``n_undefined``). A pair with a defined truth for which the method returns no
pose (an empty side, no hypothesis) counts as a failure at every bound and as an infinite error
in the medians (``n_no_pose``). The true pose carries the detections' own noise (depth, and GNSS
in the world frame), so neither error reaches 0 even for a perfect estimate.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coid.data.encounter import camera_pose
from coid.data.types import CLASS_NAMES, DataError, Pair, bev_basis, yaw_of
from coid.matchers.pose_answer import pose_matrix
from coid.matchers.registration import kabsch_2d

MIN_TRUE = 2
BOUNDS = ((1.0, 1.0), (2.0, 2.0), (3.0, 3.0))  # (metres, degrees)
TRUTHS = {"fit": "fit on the true pairs", "clean": "the sensors' clean poses"}


@dataclass
class PoseError:
    """One pair's pose error; every value inf where the method returned no pose."""

    rre_deg: float
    rte_m: float
    object_m: np.ndarray  # [g] displacement at each of a's truly matched objects, metres
    true_yaw_deg: float = np.nan  # |yaw| and |t| of the true pose (which scenario a run is)
    true_t_m: float = np.nan
    axis_err: np.ndarray | None = None  # [3] |error| per translation axis (at the RTE's
    # reference point) and of yaw (degrees)
    spread: np.ndarray | None = None  # [3] the answer's t_std and yaw_std_deg, where it has them
    truth: str = "fit"  # a key of TRUTHS


def is_world(pose: dict) -> bool:
    return str(pose.get("frame", "")).startswith("world")


def true_pose(pair: Pair, world: bool):
    """(R [2, 2], t [2], a's truly matched points [g, 2]) fit on the true correspondences, or
    None where the truth defines no pose (fewer than ``MIN_TRUE`` of them)."""
    gt = pair.ground_truth()
    if len(gt) < MIN_TRUE:
        return None
    a, b = (pair.a.world_xy, pair.b.world_xy) if world else (pair.a.bev, pair.b.bev)
    a, b = a[gt[:, 0]].astype(np.float64), b[gt[:, 1]].astype(np.float64)
    if world:  # the correction's rotation is the GNSS yaw error: taken as none (see above)
        return np.eye(2), (b - a).mean(0), a
    r, t = kabsch_2d(a, b)
    return r, t, a


def clean_true_pose(pair: Pair, world: bool):
    """(R [2, 2], t [2]) of the true relative pose from the sensors' clean camera-to-world
    poses: bird's-eye a -> b, or with GNSS (``world``) the correction that takes a's GNSS-placed
    world x-y onto b's. DataError where a side lacks a clean pose (or, with GNSS, a GNSS one)."""
    need = ("clean_pose", "gnss_pose") if world else ("clean_pose",)
    obs = (pair.a, pair.b)
    if any(getattr(o, k) is None for o in obs for k in need):
        raise DataError(f"pair {pair.pair_id}: --pose-truth clean needs {' and '.join(need)} "
                        "on both sides (simulated data has them); use --pose-truth fit")
    ca, cb = (np.asarray(o.clean_pose, np.float64) for o in obs)
    if world:  # b's GNSS frame of a point that a's GNSS frame places at w
        ga, gb = (np.asarray(o.gnss_pose, np.float64) for o in obs)
        k = gb @ np.linalg.inv(cb) @ ca @ np.linalg.inv(ga)
        q, t = k[:3, :3], k[:3, 3]
    else:  # a's sensor frame to b's, in each one's (u right, v forward, up) axes
        m = np.linalg.inv(cb) @ ca
        ba, bb = bev_basis(pair.a.frame), bev_basis(pair.b.frame)
        q, t = bb @ m[:3, :3] @ ba.T, bb @ m[:3, 3]
    y = yaw_of(q)  # level sensors: q turns about the vertical only
    return np.array([[np.cos(y), -np.sin(y)], [np.sin(y), np.cos(y)]]), t[:2].copy()


def reference_point(pair: Pair, world: bool, fallback: np.ndarray) -> np.ndarray:
    """[2] where RTE is measured: a's camera (the bird's-eye origin; its map position with GNSS,
    else the centroid of ``fallback`` where no camera pose can be had)."""
    if not world:
        return np.zeros(2)
    cam = camera_pose(pair.a)
    return np.asarray(cam[1][:2], np.float64) if cam is not None else fallback.mean(0)


def rotation_deg(r: np.ndarray) -> float:
    return abs(float(np.degrees(yaw_of(r))))


def pose_error(pair: Pair, pose: dict | None, truth: str = "fit") -> PoseError | None:
    """The error of ``pose`` (None: the method returned none) on ``pair`` against ``truth``
    (a key of ``TRUTHS``); None where the pair's true pairs define no pose."""
    if truth not in TRUTHS:
        raise ValueError(f"pose truth {truth!r}: expected one of {', '.join(TRUTHS)}")
    if pose is None:  # the truth's frame does not matter: only whether it is defined
        g = len(pair.ground_truth())
        return PoseError(np.inf, np.inf, np.full(g, np.inf), axis_err=np.full(3, np.inf),
                         truth=truth) if g >= MIN_TRUE else None
    world = is_world(pose)
    fitted = true_pose(pair, world)
    if fitted is None:
        return None
    rt, tt, a = fitted
    if truth == "clean":
        rt, tt = clean_true_pose(pair, world)
    r, t = pose_matrix(pose)
    p = reference_point(pair, world, a)
    e = (r @ p + t) - (rt @ p + tt)
    moved = np.linalg.norm((a @ r.T + t) - (a @ rt.T + tt), axis=1)
    rre = rotation_deg(r @ rt.T)
    spread = (np.array([*pose["t_std"], pose["yaw_std_deg"]], np.float64)
              if "t_std" in pose and "yaw_std_deg" in pose else None)
    return PoseError(rre, float(np.linalg.norm(e)), moved, rotation_deg(rt),
                     float(np.linalg.norm(tt)), np.array([*np.abs(e), rre]), spread, truth)


def spread_cover(errors: list[PoseError | None], world: bool) -> dict:
    """``pose.spread`` of ``coid evaluate --json``: per axis, the share of the pairs with a
    defined truth and a spread whose |error| lies within it (``n_pairs`` of them;
    ``n_no_spread`` had a truth but no spread: no pose, or under two matches)."""
    defined = [e for e in errors if e is not None]
    both = [e for e in defined if e.spread is not None and e.axis_err is not None]
    out = {"truth": TRUTHS[defined[0].truth] if defined else TRUTHS["fit"],
           "n_pairs": len(both), "n_no_spread": len(defined) - len(both)}
    if both:
        hit = np.array([e.axis_err <= e.spread for e in both]).mean(0)
        out["cover"] = dict(zip(("x", "y" if world else "z", "yaw"), map(float, hit)))
    return out


def success_key(m: float, deg: float) -> str:
    return f"{m:g}m_{deg:g}deg"


def summary(errors: list[PoseError | None], n_no_pose: int, frame: str) -> dict:
    """``pose`` of ``coid evaluate --json``: medians and success rates over the pairs with a
    defined truth (``n_pairs``)."""
    defined = [e for e in errors if e is not None]
    rre = np.array([e.rre_deg for e in defined])
    rte = np.array([e.rte_m for e in defined])
    out = {"frame": frame, "n_pairs": len(defined), "n_undefined": len(errors) - len(defined),
           "n_no_pose": n_no_pose,
           "truth": TRUTHS[defined[0].truth] if defined else TRUTHS["fit"]}
    if not defined:
        return out
    success = {}
    for m, deg in BOUNDS:
        success[success_key(m, deg)] = float(np.mean((rte <= m) & (rre <= deg)))
    for m, _ in BOUNDS:
        success[f"{m:g}m"] = float(np.mean(rte <= m))
    for _, deg in BOUNDS:
        success[f"{deg:g}deg"] = float(np.mean(rre <= deg))
    out.update({"rre_deg_median": float(np.median(rre)), "rte_m_median": float(np.median(rte)),
                # an order statistic: a failure's inf must not be interpolated with
                "rre_deg_p90": float(np.quantile(rre, 0.9, method="higher")),
                "rte_m_p90": float(np.quantile(rte, 0.9, method="higher")), "success": success,
                "spread": spread_cover(errors, frame.startswith("world"))})
    return out


def of_outcomes(outcomes) -> dict | None:
    """The ``pose`` summary of an evaluation's outcomes; None where the method returns no pose
    for any pair (it estimates none)."""
    frames = [o.extra["relative_pose"].get("frame", "") for o in outcomes
              if "relative_pose" in o.extra]
    if not frames:
        return None
    n_no_pose = sum(o.pose_error is not None and not np.isfinite(o.pose_error.rte_m)
                    for o in outcomes)
    return summary([o.pose_error for o in outcomes], n_no_pose, frames[0])


def describe(p: dict) -> list[str]:
    """The lines ``coid evaluate`` prints for a ``pose`` summary."""
    if "success" not in p:
        return [f"pose        no pair's truth defines a pose ({p['n_undefined']} pairs with "
                f"fewer than {MIN_TRUE} true correspondences)"]
    s = p["success"]
    joint = ", ".join(f"{s[success_key(m, d)]:.1%} at ({m:g} m, {d:g}°)" for m, d in BOUNDS)
    alone = ", ".join([f"{s[f'{m:g}m']:.1%} ≤ {m:g} m" for m, _ in BOUNDS]
                      + [f"{s[f'{d:g}deg']:.1%} ≤ {d:g}°" for _, d in BOUNDS])
    notes = [f"{p['n_undefined']} pairs without a defined truth left out"] \
        if p["n_undefined"] else []
    if p["n_no_pose"]:
        notes.append(f"{p['n_no_pose']} without an estimate counted as failures")
    return [f"pose        {p['frame']}, over {p['n_pairs']} pairs"
            + (f" ({'; '.join(notes)})" if notes else "")
            + f": RRE median {p['rre_deg_median']:.2f}° (90th percentile "
            f"{p['rre_deg_p90']:.2f}°), RTE median {p['rte_m_median']:.2f} m "
            f"({p['rte_m_p90']:.2f} m)",
            f"success     {joint}; alone: {alone}"] + spread_lines(p.get("spread"))


def spread_lines(c: dict | None) -> list[str]:
    if not c or "cover" not in c:
        return []
    axes = ", ".join(f"{k} {v:.1%}" for k, v in c["cover"].items())
    left = f"; {c['n_no_spread']} without a spread left out" if c["n_no_spread"] else ""
    return [f"spread      |error| ≤ spread: {axes} of {c['n_pairs']} pairs (68 % asked; "
            f"truth: {c['truth']}{left})"]


BY = ("run", "class", "range", "covisible", "encounter")
PER_OBJECT = ("class", "range")  # grouped by a's truly matched objects; the others by pair


def _group_keys(o, by: str) -> list[str]:
    """One key per pair (run, covisible count, encounter) or per true correspondence."""
    if by == "run":
        return [o.run]
    if by == "encounter":
        return [o.encounter or "unknown"]
    if by == "covisible":
        return [str(len(o.gt)) if len(o.gt) < 8 else "8+"]
    idx = o.gt[:, 0]
    if by == "class":
        return [CLASS_NAMES.get(int(v), str(int(v))) for v in o.label_a[idx]]
    from coid.eval.protocol import RANGE_BINS, _range_name  # the F1 by range's bins

    return [_range_name(b) for b in np.digitize(o.range_a[idx], RANGE_BINS[1:-1])]


def breakdown(outcomes, by: str, tol: float = 3.0) -> dict:
    """{group: {"pairs", "objects" (per-object groups), "wrong" (off by >= ``tol`` m: a pair's
    largest displacement at its true partners, or the object's own), medians of RRE, RTE and
    of the true pose's |yaw| and |t|, "success" at the joint bounds}, ..., "all": {...}}, over
    the pairs with a defined truth. Class and range group a's truly matched objects, each
    carrying its pair's RRE and RTE."""
    if by not in BY:
        raise ValueError(f"--by {by}: expected one of {', '.join(BY)}")
    rows: dict[str, list] = {}
    for o in outcomes:
        e = o.pose_error
        if e is None:
            continue
        keys = _group_keys(o, by)
        per_object = by in PER_OBJECT
        for k, key in enumerate(keys):
            off = e.object_m[k] if per_object else (e.object_m.max() if len(e.object_m) else 0)
            for g in (key, "all"):
                rows.setdefault(g, []).append((o.pair_id, e, float(off)))
    return {g: _group_row(v, tol, by in PER_OBJECT) for g, v in sorted(rows.items())}


def _group_row(v: list, tol: float, per_object: bool) -> dict:
    rre = np.array([e.rre_deg for _, e, _ in v])
    rte = np.array([e.rte_m for _, e, _ in v])
    row = {"pairs": len({pid for pid, _, _ in v}), "wrong": int(sum(off >= tol for *_, off in v)),
           "rre_deg_median": float(np.median(rre)), "rte_m_median": float(np.median(rte)),
           "true_yaw_deg": _median([e.true_yaw_deg for _, e, _ in v]),
           "true_distance_m": _median([e.true_t_m for _, e, _ in v]),
           "success": {success_key(m, d): float(np.mean((rte <= m) & (rre <= d)))
                       for m, d in BOUNDS}}
    if per_object:
        row["objects"] = len(v)
    return row


def _median(x: list) -> float:
    x = [v for v in x if np.isfinite(v)]
    return float(np.median(x)) if x else float("nan")
