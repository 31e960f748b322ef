"""Cues that tell a true relative pose from a chance alignment, without GNSS.

A few covisible objects often fit several rigid alignments about equally well; these cues look
at what else each hypothesis (R, t) (a's bird's-eye frame onto b's) implies:

- ``vehicle``: the other vehicle is often one of the detections. A hypothesis puts b's camera at
  R^T (-t) in a's frame; where that lies inside a's view, a detection of a vehicle class near it
  supports the pose (and the same for a's camera at t in b's frame). Its distance absorbs the
  camera's mounting offset. ``veh_in_view`` alone (the other camera inside the view) is no
  evidence: it says which encounter a pose implies (a follower sees its leader, not the other way
  round), so a ranker that reads it learns the training runs' mix of encounters. ``veh_miss``
  is the evidence against: the other camera in view, near, in no nearer object's shadow, and no
  vehicle detected there.
- ``occluded_lone``: objects a pose puts inside the other camera's view with no partner there,
  but not counting those in the shadow of a nearer object (or of the observing vehicle).
- ``first``, ``vis_first``: the hypothesis the support (and any prior) ranked first, and the one
  the visibility re-ranking (support - visibility_weight * lone objects in view) would choose.
- ``gain``, ``n_probable``, ``p_mean``: what the learned scorer makes of the candidates after
  each hypothesis: the summed log-odds beyond p_min of its one-to-one assignment (what the
  decision maximises), how many matches it decides, and their mean probability. Appearance and
  classes enter here; they need the scorer (``probabilities``), so only where it is given.
- ``app_inlier``, ``hog_inlier``: the learned appearance similarity (s_app) and the HOG cosine of
  the hypothesis's inlier assignment, less the pair's mean (no scorer needed, only s_app/hog).
- ``rms``, ``tight``: the inliers' root-mean-square residual, and how many lie within a metre.
- ``near_lone``: ``occluded_lone`` within ``NEAR_RANGE`` of its viewer, where a miss is surest.
- ``grid_dev``, ``off_grid``: a road-layout prior, not evidence: on a grid of streets (CAD's
  town, the simulator's crossings) two vehicles' headings differ by about a multiple of 90
  degrees, a chance alignment's by anything. ``grid_dev`` is the hypothesis's relative yaw's
  distance to the nearest multiple (degrees), ``off_grid`` whether it exceeds ``GRID_TOL_DEG``.
  Where streets meet at other angles it is wrong: the option ``grid_prior`` False makes both
  cues the same for every hypothesis of a pair, so that they no longer rank.
- ``height``: both sensors sit at about the same height above the road, so matched objects
  have about the same height in their sensor frames (``Observation.height``).

``hypothesis_cues`` returns them as arrays over the hypotheses; a ``Ranker`` (fit by ``coid
fit-coid``) combines them into one score per hypothesis: linearly (``rank_scores``), or by a
small MLP on each cue and its difference to the pair's best (``relative_cues``).
"""

from __future__ import annotations

import numpy as np

from coid.matchers.assign import assign
from coid.matchers.registration import lengths, prior_displacement, residuals, score_poses
from coid.matchers.views import in_view, lone_in_view, view_fovs

VEHICLES = (2, 5, 7)  # car, bus, truck: what the other connected vehicle is detected as
VEHICLE_NEAR = 4.0  # m, camera to its vehicle's detected centre (mounting offset + depth)
VEHICLE_RANGE = 100.0  # m: the two vehicles are 28-60 m apart in most of CAD's pairs
VEHICLE_MISS_RANGE = 40.0  # m: nearer than this, an unoccluded vehicle is expected detected
CAR_WIDTH = 2.0  # m, the shadow an occluder casts
NEAR_RANGE = 15.0  # m: an unoccluded object nearer than this is seldom missed
GRID_TOL_DEG = 10.0  # the true relative yaw of 95 % of CAD's pairs 069-083 lies this near k * 90
CUES = ("first", "vis_first", "support", "n_inliers", "lone_in_view", "occluded_lone",
        "veh_in_view", "veh_hit", "veh_dist", "veh_miss", "grid_dev", "off_grid", "height",
        "height_bad")
INLIER_CUES = ("rms", "tight", "near_lone")  # geometry of each hypothesis's inliers
APPEARANCE_CUES = ("app_inlier", "hog_inlier")  # need s_app / hog
SCORER_CUES = ("gain", "n_probable", "p_mean")  # need the scorer's probabilities
# the ones the learned re-rankings read, chosen out of fold over three folds of whole runs
# 069-083 and on simulated follow-the-leader pairs (the model card, checkpoints/coid.md): the
# linear ranker (coid-nognss's default) RANK_CUES, the MLP ranker (coid-nognss-track's) those and
# the road-grid prior
GRID_CUES = ("grid_dev", "off_grid")  # the road-layout prior, which the option grid_prior drops
RANK_CUES = ("first", "vis_first", "support", "n_inliers", "lone_in_view", "occluded_lone",
             "veh_hit", "veh_miss")
MLP_RANK_CUES = RANK_CUES + GRID_CUES


# the track's prior as cues (coid-nognss-track, option pose_prior "learned"): the ranker's own
# score and how far each hypothesis lies from the previous frame's estimate, weighed by a linear
# track ranker (``nognss_track_rank_*``, fit by ``coid_fit.fit_track_rank`` on the training
# runs' tracks; ``scripts/track_rank_study.py`` adds one to a file, fit-coid does not)
PRIOR_CUES = ("rank_score", "prior_kernel", "prior_dist", "prior_dyaw", "prior_nearest",
              "prior_kernel_conf", "prior_narrow_conf", "prior_wide_conf")
PRIOR_DIST_CAP, PRIOR_DYAW_CAP = 20.0, 30.0  # m, deg: beyond, a hypothesis is simply elsewhere


def prior_cues(a, rs, ts, prior, sigma: float, confidence: float = 1.0) -> dict:
    """{cue: [H]} of the poses (R [H, 2, 2], t [H, 2]) against the prior (R0, t0): the largest
    displacement of a's objects (m, capped; ``registration.prior_displacement``), its kernel
    exp(-d^2 / 2 sigma^2), the yaw difference (deg, capped), the hypothesis nearest the prior,
    and the kernel times ``confidence`` (the previous answer's ranking probability): a prior
    from a near-tied frame should count less than one from a sure frame; the same at half and
    twice the width (``narrow``, ``wide``), so that a linear ranker can shape the kernel."""
    r0, t0 = np.asarray(prior[0], np.float64), np.asarray(prior[1], np.float64)
    d = prior_displacement(a, rs, ts, prior) if len(a) else lengths(ts - t0)
    yaw = np.arctan2(rs[:, 1, 0], rs[:, 0, 0]) - np.arctan2(r0[1, 0], r0[0, 0])
    dyaw = np.degrees(np.abs((yaw + np.pi) % (2 * np.pi) - np.pi))
    kernel = np.exp(-0.5 * (d / sigma) ** 2)
    nearest = np.zeros(len(rs))
    nearest[int(np.argmin(d))] = 1.0
    return {"prior_kernel": kernel, "prior_dist": np.minimum(d, PRIOR_DIST_CAP),
            "prior_dyaw": np.minimum(dyaw, PRIOR_DYAW_CAP), "prior_nearest": nearest,
            "prior_kernel_conf": kernel * float(confidence),
            "prior_narrow_conf": np.exp(-0.5 * (2 * d / sigma) ** 2) * float(confidence),
            "prior_wide_conf": np.exp(-0.5 * (d / (2 * sigma)) ** 2) * float(confidence)}


def _vehicle(points, labels, cameras, fov_deg):
    """[H] arrays (camera inside the view, a vehicle detection within VEHICLE_NEAR, distance to
    it, the camera near, unshadowed and with no such detection) of the other camera placed at
    each of ``cameras`` [H, 2] by the hypotheses."""
    seen = in_view(cameras, fov_deg, VEHICLE_RANGE)
    cars = points[(labels[:, None] == VEHICLES).any(1)] if labels is not None else points
    d = (lengths(cars[None] - cameras[:, None]).min(1) if len(cars)
         else np.full(len(cameras), np.inf))
    hit = seen & (d < VEHICLE_NEAR)
    miss = (~hit & in_view(cameras, fov_deg, VEHICLE_MISS_RANGE)
            & ~shadowed(cameras[:, None], points)[:, 0])
    return seen, hit, np.where(seen, np.minimum(d, 20.0), 0.0), miss


def shadowed(p, occluders, width: float = CAR_WIDTH) -> np.ndarray:
    """[..., n] bool: bird's-eye points p [..., n, 2] (camera at the origin) behind one of
    ``occluders`` [..., k, 2] (leading dimensions broadcast: one set per hypothesis, say):
    nearer by more than a metre, within the angle its width subtends."""
    lead = np.broadcast_shapes(p.shape[:-2], occluders.shape[:-2])
    if p.shape[-2] == 0 or occluders.shape[-2] == 0:
        return np.zeros((*lead, p.shape[-2]), bool)
    rp, ro = lengths(p), lengths(occluders)
    ang = (np.arctan2(p[..., 0], p[..., 1])[..., :, None]
           - np.arctan2(occluders[..., 0], occluders[..., 1])[..., None, :])
    ang = np.abs((ang + np.pi) % (2 * np.pi) - np.pi)
    half = np.arctan2(width / 2, np.maximum(ro, 0.5))[..., None, :]
    return ((ro[..., None, :] < rp[..., :, None] - 1.0) & (ang < half)).any(-1)


def hypothesis_cues(pair, a, b, allowed, poses, options, names=CUES, s_app=None, hog=None,
                    probabilities=None, p_min: float = 0.5) -> dict[str, np.ndarray]:
    """{cue: [H]} for the poses [(R, t, n_inliers), ...] of a pair (a, b: [n, 2], [m, 2]), all
    hypotheses at once; the height, inlier, appearance and scorer cues (an assignment per pose)
    only where ``names`` holds them; ``s_app``, ``hog`` [n, m]; ``probabilities(R, t, n_in)``
    -> p [n, m], the scorer's after a pose."""
    inlier, rng = options["inlier"], options["visibility_range"]
    fov_a, fov_b = view_fovs(pair, options["fov_deg"], options["lidar_fov_deg"])
    rs = np.stack([q[0] for q in poses])
    ts = np.stack([q[1] for q in poses])
    out = {c: np.zeros(len(poses)) for c in CUES}
    out["first"][0] = 1.0  # the best by support (and prior) before re-ranking
    out["support"] = score_poses(a, b, allowed, rs, ts, inlier)
    out["n_inliers"] = np.array([float(q[2]) for q in poses])
    # the lone objects in view, and each frame in the other's, per hypothesis
    va, vb, a_in_b, b_in_a = lone_in_view(a, b, allowed, rs, ts, inlier, (fov_a, fov_b), rng)
    out["lone_in_view"] = (va.sum(1) + vb.sum(1)).astype(np.float64)
    cam_b = (-ts[:, None] @ rs)[:, 0]  # b's camera, -t @ R, in a's frame
    # the shadows of what each camera saw, and of the other vehicle itself
    occ_b = np.concatenate([np.broadcast_to(b, (len(ts), *b.shape)), ts[:, None]], 1)
    occ_a = np.concatenate([np.broadcast_to(a, (len(ts), *a.shape)), cam_b[:, None]], 1)
    seen_a, seen_b = va & ~shadowed(a_in_b, occ_b), vb & ~shadowed(b_in_a, occ_a)
    out["occluded_lone"] = (seen_a.sum(1) + seen_b.sum(1)).astype(np.float64)
    sa, ha, da, ma = _vehicle(a, pair.a.label, cam_b, fov_a)
    sb, hb, db, mb = _vehicle(b, pair.b.label, ts, fov_b)  # a's camera, in b's frame
    out["veh_in_view"] = (sa.astype(np.float64) + sb)
    out["veh_hit"] = (ha.astype(np.float64) + hb)
    out["veh_dist"] = da + db
    out["veh_miss"] = (ma.astype(np.float64) + mb)
    yaw = np.degrees(np.arctan2(rs[:, 1, 0], rs[:, 0, 0]))
    out["grid_dev"] = np.abs(yaw - 90.0 * np.round(yaw / 90.0))
    out["off_grid"] = (out["grid_dev"] > GRID_TOL_DEG).astype(np.float64)
    if "height" in names:
        ya, yb = pair.a.height, pair.b.height
        for h, r, t in zip(range(len(poses)), rs, ts):
            i, j = assign(np.where(allowed, residuals(a, b, r, t), np.inf), inlier)
            if len(i):
                dy = np.abs(ya[i] - yb[j])
                out["height"][h] = float(dy.mean())
                out["height_bad"][h] = float((dy > 1.0).sum())
    if set(names) & {*INLIER_CUES, *APPEARANCE_CUES}:
        near = ((seen_a & (np.linalg.norm(a_in_b, axis=-1) < NEAR_RANGE)).sum(1)
                + (seen_b & (np.linalg.norm(b_in_a, axis=-1) < NEAR_RANGE)).sum(1))
        out.update(inlier_cues(a, b, allowed, rs, ts, inlier, s_app, hog))
        out["near_lone"] = near.astype(np.float64)
    if probabilities is not None and set(names) & set(SCORER_CUES):
        out.update(scorer_cues(poses, probabilities, p_min))
    vis = out["support"] - options["visibility_weight"] * out["lone_in_view"]
    out["vis_first"][int(np.argmax(vis))] = 1.0
    return out


def inlier_cues(a, b, allowed, rs, ts, inlier: float, s_app=None, hog=None) -> dict:
    """{rms, tight, app_inlier, hog_inlier: [H]} of each pose's one-to-one inlier assignment."""
    out = {c: np.zeros(len(rs)) for c in (*INLIER_CUES[:2], *APPEARANCE_CUES)}
    mean_app = float(s_app[allowed].mean()) if s_app is not None and allowed.any() else 0.0
    mean_hog = float(hog[allowed].mean()) if hog is not None and allowed.any() else 0.0
    for h, (r, t) in enumerate(zip(rs, ts)):
        d = residuals(a, b, r, t)
        i, j = assign(np.where(allowed, d, np.inf), inlier)
        if not len(i):
            out["rms"][h] = inlier
            continue
        out["rms"][h] = float(np.sqrt((d[i, j] ** 2).mean()))
        out["tight"][h] = float((d[i, j] < 1.0).sum())
        if s_app is not None:
            out["app_inlier"][h] = float((s_app[i, j] - mean_app).sum())
        if hog is not None:
            out["hog_inlier"][h] = float((hog[i, j] - mean_hog).sum())
    return out


def scorer_cues(poses, probabilities, p_min: float) -> dict:
    """{gain, n_probable, p_mean: [H]}: the scorer's one-to-one assignment beyond p_min after each
    pose (``gnss_pose.assignment_gain``'s sum, its size, its mean probability)."""
    out = {c: np.zeros(len(poses)) for c in SCORER_CUES}
    z0 = float(np.log(p_min / (1 - p_min)))
    for h, (r, t, n_in) in enumerate(poses):
        p = probabilities(r, t, n_in)
        z = np.log(np.clip(p, 1e-6, 1 - 1e-6) / np.clip(1 - p, 1e-6, None))
        i, j = assign(-z, -z0)
        out["gain"][h] = float((z[i, j] - z0).sum())
        out["n_probable"][h] = float(len(i))
        out["p_mean"][h] = float(p[i, j].mean()) if len(i) else 0.0
    return out


def rank_scores(cues: dict[str, np.ndarray], weights: dict[str, float]) -> np.ndarray:
    """[H] sum of weight * cue (the support's weight is among them)."""
    return sum(float(w) * np.asarray(cues[c], np.float64) for c, w in weights.items())


def relative_cues(x, group=None) -> np.ndarray:
    """[N, 2C]: the cues x [N, C] and each less its group's largest (what a hypothesis has
    against the best rival of its own pair), the MLP ranker's input; ``group`` None: one pair
    (the matcher's case, without the grouping's cost)."""
    if group is None:
        return np.concatenate([x, x - x.max(0)], 1)
    _, inv = np.unique(group, return_inverse=True)
    top = np.full((inv.max() + 1, x.shape[1]), -np.inf)
    np.maximum.at(top, inv, x)
    return np.concatenate([x, x - top[inv]], 1)


class Ranker:
    """The learned re-ranking a weights file holds: ``names`` (the cues read) and either linear
    weights on them or an MLP {mu, sd, w, W, c, v} (``train.pose_rank.fit_mlp_ranker``):
    score = w . z + v . tanh(W z + c), z the standardised ``relative_cues``."""

    def __init__(self, names, linear=None, mlp: dict | None = None, parts=()):
        self.names = tuple(str(c) for c in names)
        self.linear = None if linear is None else dict(zip(self.names, map(float, linear)))
        self.mlp = mlp
        self.parts = tuple(parts)  # [(share, Ranker)] of a blend, else empty

    @classmethod
    def blend(cls, linear: Ranker, mlp: Ranker, mlp_share: float) -> Ranker:
        """A product of the two rankers' softmaxes, (1 - mlp_share) * linear + mlp_share * mlp
        scores: the linear ranker's support-led order tempers the MLP's sharper reading of the
        road-grid prior, which is CAD's street layout rather than evidence (the model card)."""
        names = tuple(dict.fromkeys((*linear.names, *mlp.names)))
        return cls(names, parts=((1.0 - mlp_share, linear), (mlp_share, mlp)))

    @classmethod
    def of(cls, w, pre: str, kind: str = "linear"):
        """The ranker of ``kind`` ("linear": ``{pre}rank_cues``, ``_w``; "mlp":
        ``{pre}rank_mlp_cues``, ``_mu`` ...) stored in weights ``w``, or None."""
        if kind == "mlp" and pre + "rank_mlp_w" in w:
            return cls(w[pre + "rank_mlp_cues"],
                       mlp={k: np.asarray(w[f"{pre}rank_mlp_{k}"], np.float64)
                            for k in ("mu", "sd", "w", "W", "c", "v")})
        if kind == "linear" and pre + "rank_w" in w:
            return cls(w[pre + "rank_cues"], linear=w[pre + "rank_w"])
        return None

    def scores(self, cues: dict[str, np.ndarray]) -> np.ndarray:
        """[H] scores of one pair's hypotheses from their cues."""
        if self.parts:
            return sum(share * r.scores(cues) for share, r in self.parts)
        if self.linear is not None:
            return rank_scores(cues, self.linear)
        x = np.stack([np.asarray(cues[c], np.float64) for c in self.names], 1)
        return mlp_scores(self.mlp, x)


def mlp_scores(model: dict, x, group=None) -> np.ndarray:
    """[N] the MLP ranker's scores of cues x [N, C] grouped by pair (``group`` [N]; None: one
    pair)."""
    z = (relative_cues(x, group) - model["mu"]) / model["sd"]
    return z @ model["w"] + np.tanh(z @ model["W"].T + model["c"]) @ model["v"]
