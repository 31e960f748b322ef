"""coid's own matcher: explicit relative-pose estimation with learned similarity.

1. Appearance: a learned metric on HOG (``scorer.embed``).
2. Relative pose: with GNSS (``coid``), the translation that the most class-consistent candidates
   agree on in the world frame; without (``coid-nognss``), 2-point rigid hypotheses in the
   bird's-eye plane scored by their soft one-to-one support (optionally, the best few re-ranked
   by visibility: a pose that puts objects inside the other camera's view where it saw nothing
   is penalised).
3. Match probability: an MLP on every candidate's residual after alignment, its ambiguity (margin
   to the next-best partner), appearance, classes and ranges.
4. Refinement (off by default; the model card says why): the pose refit by weighted Procrustes
   on the probable matches, and 3. again.
5. Decision: Hungarian on -logit(p) clipped at -logit(p_min), i.e. the one-to-one assignment with
   dustbins that maximises the summed log-odds; confidence = p.

Where both sides have 3D boxes (option ``box_cues``), size and relative yaw gate the candidates:
before the pose with GNSS, inside every rigid hypothesis without, and p after it (``boxcues``).

The estimated relative pose is returned with its uncertainty in ``Matches.extra``.
"""

from __future__ import annotations

import warnings

import numpy as np

from coid.data.types import CLASS_NAMES, DataError, Matches, Observation, Pair
from coid.matchers import boxcues
from coid.matchers.assign import assign
from coid.matchers.base import Matcher
from coid.matchers.boxcues import BoxCues
from coid.matchers.geometric import GeometricNoGnssMatcher, GnssConsensusMatcher, class_mask
from coid.matchers.gnss_pose import best_by_assignment, translation_hypotheses
from coid.matchers.pose_answer import logit, pose_estimate, pose_matrix
from coid.matchers.pose_cues import GRID_CUES, Ranker, hypothesis_cues, prior_cues
from coid.matchers.registration import (
    kabsch_2d,
    prior_bonus,
    residuals,
    rigid_two_point_poses,
    score_poses,
    translation_consensus,
)
from coid.matchers.registry import shipped_weights
from coid.matchers.scorer import (
    PairScorer,
    as_float32,
    candidate_features,
    embed,
    padded_features,
)
from coid.matchers.view_gate import in_other_view, view_excess
from coid.matchers.views import unexplained_in_view, view_fovs

# Why each default is what it is (the measurements) is in the model card, checkpoints/coid.md.
DEFAULTS = {
    "inlier": 3.0,  # soft-support radius of pose hypotheses (m)
    "candidate_radius": 8.0,  # GNSS: pairs closer than this hypothesise a correction (m)
    "prior_sigma": 6.0,  # GNSS: weak prior on the correction's size (m)
    "appearance_weight": 0.0,  # no GNSS: support scaled by exp(w * (s_app - 1))
    "refine": 0,  # weighted-Procrustes refinement rounds
    "refine_p": 0.5,  # the matches a refinement round refits on: p above this
    # GNSS: the best `gnss_hypotheses` distinct corrections by support, the one kept whose
    # assignment sums the most log-odds beyond p_min (gnss_pose; 1 = support alone); where a
    # track predicts the correction (coid-track), that one
    "gnss_hypotheses": 1,
    # after the pose, candidates whose a-object lies outside b's view or b-object outside a's
    # (by more than view_margin_deg beyond its viewer's fov_deg / 2, lidar_fov_deg / 2 a LiDAR
    # frame's) cannot match (view_gate)
    "view_gate": False,
    "view_margin_deg": 0.0,
    # {class name: p_min} for candidates whose a-object is of that class (the others keep the
    # threshold): their log-odds shifted so that the one threshold acts as that class's
    "class_p_min": None,
    # no GNSS: the best `hypotheses` distinct poses by support are re-ranked (1 = support alone;
    # coid-nognss takes 8, below):
    # "learned": by the checkpoint's weights on the cues of pose_cues (the other vehicle as a
    # detection, occlusion-aware visibility), support order where it has none;
    # "visibility": support + prior bonus - visibility_weight * (objects each pose puts inside
    # the other camera's view, within visibility_range, with no partner there)
    "hypotheses": 1,
    "rerank": "learned",
    # learned re-ranking: a pair whose best pose has a ranking probability under this is
    # ambiguous; with prune_ambiguous it keeps only the matches probable under both of its two
    # best poses (off: it cost 0.001 F1 out of fold, the model card)
    "ambiguity": 0.5,
    "prune_ambiguous": False,
    # learned re-ranking: the weights file's linear ranker, its MLP ranker (with the road-grid
    # prior), or "blend": (1 - ranker_mlp_share) * the linear one's scores + ranker_mlp_share *
    # the MLP's (coid-nognss's and coid-nognss-track's defaults, below; the model card)
    "ranker": "linear",
    "ranker_mlp_share": 0.95,
    # learned re-ranking: read the road-layout prior (pose_cues.GRID_CUES: relative yaws near
    # a multiple of 90 degrees, as on CAD's and the simulator's street grids); False where
    # streets meet at other angles
    "grid_prior": True,
    "visibility_weight": 0.5,
    "visibility_range": 30.0,  # m
    "fov_deg": 120.0,  # the cameras' horizontal field of view (CAD's)
    # a LiDAR frame's: all round, or a camera's where its detections were stored in a LiDAR
    # frame (coid simulate --format opencood writes the simulator's camera views so)
    "lidar_fov_deg": 360.0,
    # no GNSS, sequences: the previous frame's pose as a prior (coid-nognss-track)
    "track": False,
    "track_max_gap": 5,  # frames; a longer gap starts the track afresh
    # tracking: where the track gives a prior, its support plus the prior bonus alone choose
    # (one hypothesis); the re-ranking's cues only where it does not (True: always re-rank)
    "track_rerank": False,
    "pose_prior_weight": 2.0,  # bonus, in inlier counts, of a hypothesis agreeing with the prior
    "pose_prior_sigma": 3.0,  # metres of displacement over which the bonus fades
    # how a re-ranked hypothesis's score reads the prior: "bonus" adds pose_prior_weight times
    # the kernel; "learned" lets the weights' track ranker (pose_cues.PRIOR_CUES: the ranker's
    # score, the kernel, displacement, yaw difference, the previous answer's confidence) score
    # it (issue 15j, the model card); the bonus where the weights hold no track ranker
    "pose_prior": "bonus",
    "prior_pose": None,  # a given prior {"yaw_deg", "t"} (a live stack passes the last answer)
    # "truth": the pose fit on the ground-truth correspondences instead of estimated, a
    # diagnostic bound (what the scorer reaches when the pose is right), never a result
    "pose": "estimate",
    **boxcues.DEFAULTS,
}


# The most objects a view of the CAD pairs the shipped MLPs were fit on: beyond, their count
# and margin features leave the range they saw (at 20 objects they already miss half the true
# pairs of a crowd), so coid falls back to the learning-free matcher with the same pose stage.
TRAINED_OBJECTS = 18
FALLBACK_GATE = {"gnss": GnssConsensusMatcher.default_threshold,
                 "nognss": GeometricNoGnssMatcher.default_threshold}


class CoidMatcher(Matcher):
    name = "coid"
    variant = "gnss"
    threshold_name = "p_min"
    threshold_label = "p_min (match probability)"
    needs_world = True
    uses_features = True  # where both sides have them; else the geometry-only weights
    uses_labels = True
    DEFAULTS = DEFAULTS
    TYPES = {"prior_pose": dict, "class_p_min": dict}
    CHOICES = {"pose": ("estimate", "truth"), "rerank": ("learned", "visibility"),
               "ranker": ("linear", "mlp", "blend"), "pose_prior": ("bonus", "learned"),
               **boxcues.CHOICES}

    def __init__(self, threshold: float | None = None, checkpoint: str | None = None, **options):
        self.checkpoint = checkpoint
        self.scorer = PairScorer(self.variant, checkpoint or shipped_weights(self.name))
        self.geometry_scorer = None if self.scorer.uses_appearance else self.scorer
        self.default_threshold = self.scorer.p_min
        super().__init__(threshold, **options)
        self.threshold_given = threshold is not None
        # track_key -> (frame, (R, t), ranking probability) of its last estimate
        self._track: dict[tuple, tuple] = {}

    def with_options(self, **options) -> CoidMatcher:
        new = super().with_options(**options)
        new._track = {}  # a copy keeps no track of the original's runs
        return new

    def scorer_for(self, pair: Pair) -> PairScorer:
        """The weights for this pair: the appearance-reading ones where both sides have HOG
        features, else the geometry-only ones (the shipped ``coid-noapp.npz``), whose MLP has
        no appearance input at all."""
        if has_features(pair.a) and has_features(pair.b):
            return self.scorer
        if self.geometry_scorer is None:
            if self.checkpoint is not None:
                raise DataError(
                    f"method '{self.name}': checkpoint {self.checkpoint} reads appearance "
                    "features, and a side of this pair has none; give a geometry-only one "
                    "(coid fit-coid ... --drop-feature s_app --drop-feature hog_cos) or none")
            self.geometry_scorer = PairScorer(self.variant,
                                              shipped_weights(self.name, appearance=False))
        return self.geometry_scorer

    @property
    def threshold(self) -> float:
        return self._threshold

    @threshold.setter
    def threshold(self, value: float) -> None:  # a threshold set (fit, given) holds for all
        self._threshold = value
        self.threshold_given = True

    def threshold_for(self, pair: Pair) -> float:
        if self.threshold_given:
            return self.threshold
        return self.scorer_for(pair).p_min

    def grid(self):
        return np.concatenate([np.arange(0.05, 0.95, 0.05), [0.95, 0.97, 0.99]])

    # -- the parts ---------------------------------------------------------------------------
    def fovs(self, pair: Pair) -> tuple[float, float]:
        """(a's, b's) horizontal field of view: ``fov_deg`` a camera's, ``lidar_fov_deg`` a
        LiDAR frame's."""
        return view_fovs(pair, self.options["fov_deg"], self.options["lidar_fov_deg"])

    def planes(self, pair: Pair):
        """Positions in the frame the pose is estimated in."""
        if self.variant == "gnss":
            return pair.a.world_xy.astype(np.float64), pair.b.world_xy.astype(np.float64)
        return pair.a.bev.astype(np.float64), pair.b.bev.astype(np.float64)

    def initial_pose(self, a, b, allowed, s_app, prior=None, pair=None, scorer=None, gate=None):
        return self.ranked_poses(a, b, allowed, s_app, prior, pair, scorer, gate)[0][0]

    def ranked_poses(self, a, b, allowed, s_app, prior=None, pair=None, scorer=None, gate=None):
        """(poses [(R, t, n_inliers), ...] best first, their ranking probabilities [H] or None):
        the learned re-ranking where the scorer has one, else ``pose_hypotheses``' order."""
        k = int(self.options["hypotheses"])
        if prior is not None and self.options["track"] and not self.options["track_rerank"]:
            k = 1  # the track's own last pose outranks the cues (out of fold, the model card)
        scorer = scorer or self.scorer
        rank = self.ranker_of(scorer)
        learned = (self.variant != "gnss" and k > 1 and self.options["rerank"] == "learned"
                   and rank is not None and pair is not None)
        poses = self.pose_hypotheses(a, b, allowed, s_app, prior, k, gate, rerank=not learned,
                                     fov=self.fovs(pair) if pair else None)
        if not learned or len(poses) == 1:
            return poses, None
        cues = hypothesis_cues(pair, a, b, allowed, poses, self.options, rank.names)
        if not self.options["grid_prior"]:  # the same for every hypothesis: no road grid
            cues.update({c: np.zeros(len(poses)) for c in GRID_CUES})
        score = rank.scores(cues)
        if prior is not None:
            score = self.with_prior(score, a, poses, prior, scorer, pair)
        order = np.argsort(-score, kind="stable")
        e = np.exp(score[order] - score[order[0]])
        return [poses[h] for h in order], e / e.sum()

    def with_prior(self, score, a, poses, prior, scorer: PairScorer, pair: Pair) -> np.ndarray:
        """[H] the ranker's scores of the poses with the prior read in: the fixed bonus, or
        (``pose_prior`` "learned", where the weights hold one) the track ranker's scores."""
        rs, ts = np.stack([q[0] for q in poses]), np.stack([q[1] for q in poses])
        c = self.options
        if c["pose_prior"] == "learned" and scorer.track_rank is not None:
            cues = prior_cues(a, rs, ts, prior, c["pose_prior_sigma"], self.confidence(pair))
            return scorer.track_rank.scores({**cues, "rank_score": score})
        if c["pose_prior"] == "learned":  # once a process (warnings' default filter)
            warnings.warn(f"method '{self.name}': its weights hold no track ranker "
                          "(pose_prior=learned); the prior adds the fixed bonus "
                          "(scripts/track_rank_study.py fits one)", stacklevel=2)
        if not c["pose_prior_weight"]:
            return score
        return score + prior_bonus(a, rs, ts, prior, c["pose_prior_weight"],
                                   c["pose_prior_sigma"])

    def ranker_of(self, scorer: PairScorer) -> Ranker | None:
        """The weights' re-ranking the option ``ranker`` names: linear, MLP, or their blend
        (``ranker_mlp_share`` the MLP's; the one ranker a file holds where it lacks the other,
        as files from before the MLP ranker do); None where the weights hold none."""
        kind = self.options["ranker"]
        held = {"linear": scorer.rank, "mlp": scorer.rank_mlp}
        if kind in held:
            rank = held[kind]
        elif None in held.values():
            rank = scorer.rank or scorer.rank_mlp
        else:
            return Ranker.blend(scorer.rank, scorer.rank_mlp,
                                float(self.options["ranker_mlp_share"]))
        missing = [k for k, r in held.items() if r is None and kind in (k, "blend")]
        if missing and self.variant != "gnss":  # once a process (warnings' default filter)
            instead = "the other one" if rank is not None else "support and visibility"
            warnings.warn(f"method '{self.name}': its weights hold no {' or '.join(missing)} "
                          f"pose ranker (ranker={kind}); the hypotheses are ranked by "
                          f"{instead} (refit the file with coid fit-coid)", stacklevel=2)
        return rank

    def pose_hypotheses(self, a, b, allowed, s_app, prior=None, k: int = 1, gate=None,
                        rerank: bool = True, fov=None) -> list:
        """Up to k distinct poses [(R, t, n_inliers), ...], the best first (by support, then,
        where ``rerank``, by the visibility re-ranking); ``gate``: the box cues' per-hypothesis
        candidates (``rigid_two_point_poses``); ``fov``: the sensors' fields of view
        (``view_fovs``), else the option ``fov_deg`` for both."""
        c = self.options
        if self.variant == "gnss":
            return [translation_consensus(a, b, allowed, c["candidate_radius"], c["inlier"],
                                          c["prior_sigma"])]
        weight = None if s_app is None else np.exp(c["appearance_weight"] * (s_app - 1.0))
        poses = rigid_two_point_poses(a, b, allowed, c["inlier"], length_tol=1.5, weight=weight,
                                      prior=prior, prior_weight=c["pose_prior_weight"],
                                      prior_sigma=c["pose_prior_sigma"], k=k, gate=gate)
        if len(poses) == 1 or not rerank:
            return poses
        rs = np.stack([q[0] for q in poses])
        ts = np.stack([q[1] for q in poses])
        if gate is not None:
            weight = gate(rs) * (1.0 if weight is None else weight)
        score = score_poses(a, b, allowed, rs, ts, c["inlier"], weight)
        if prior is not None and c["pose_prior_weight"]:
            score = score + prior_bonus(a, rs, ts, prior, c["pose_prior_weight"],
                                        c["pose_prior_sigma"])
        score = score - c["visibility_weight"] * unexplained_in_view(
            a, b, allowed, rs, ts, c["inlier"], fov or c["fov_deg"], c["visibility_range"])
        return [poses[h] for h in np.argsort(-score, kind="stable")]

    def prior(self, pair: Pair):
        """(R0, t0) to start from: a given prior pose, or this run's last estimate when tracking
        and the frame gap is short; else None."""
        if self.variant == "gnss":  # GNSS errors are drawn afresh each frame: nothing to carry
            return None
        if self.options["prior_pose"] is not None:
            return pose_matrix(self.options["prior_pose"])
        if not self.options["track"] or not str(pair.frame).isdigit():
            return None
        last = self._track.get(track_key(pair))
        gap = int(pair.frame) - last[0] if last else None
        return last[1] if gap is not None and 0 < gap <= self.options["track_max_gap"] else None

    def confidence(self, pair: Pair) -> float:
        """The ranking probability of the estimate ``prior`` gives for this pair (1 where it
        was not chosen among ranked hypotheses, or is a given prior pose)."""
        last = self._track.get(track_key(pair))
        return 1.0 if self.options["prior_pose"] is not None or last is None else last[2]

    def remember(self, pair: Pair, r, t, n_matches: int, confidence: float = 1.0) -> None:
        if self.options["track"] and str(pair.frame).isdigit() and n_matches >= 2:
            self._track[track_key(pair)] = (int(pair.frame), (r, t), float(confidence))

    def features(self, pair, a, b, r, t, n_in, s_app, hog, names=None) -> np.ndarray:
        """[n, m, F] candidate features after the pose (R, t): those of ``names`` (default: the
        ones the shipped scorer reads), what the MLP reads."""
        names = names or self.scorer.features
        view = (view_excess(pair, a, b, r, t, self.variant == "gnss", self.fovs(pair))
                if "view_out" in names else None)
        return candidate_features(*feature_inputs(pair, a, b, r, t, n_in, s_app, hog), names,
                                  view_out=view)

    def probabilities(self, pair, a, b, r, t, n_in, s_app, hog, scorer=None, cues=None):
        """[n, m] match probabilities: the MLP's within its training range; beyond it (a side
        with more than ``TRAINED_OBJECTS``), the learning-free matcher's on the same pose:
        logit(p) = logit(p_min) + (gate - residual) / 1 m, class mismatches 0, so that p_min
        is crossed at that matcher's gate (fit on runs 069-083) and, -logit(p) being affine in
        the residual there, the Hungarian picks that matcher's assignment. The box cues, where
        given, gate either."""
        scorer = scorer or self.scorer
        if max(len(a), len(b)) > TRAINED_OBJECTS:
            gate = FALLBACK_GATE[self.variant]
            z = logit(np.array(scorer.p_min)) + gate - np.minimum(residuals(a, b, r, t), 1e3)
            p = np.where(class_mask(pair), 1.0 / (1.0 + np.exp(-z)), 0.0)
        else:
            p = scorer.probability(self.features(pair, a, b, r, t, n_in, s_app, hog,
                                                 scorer.features))
        return p if cues is None else np.where(cues.gate(r), p, 0.0)

    def appearance(self, pairs: list[Pair]) -> list[tuple[np.ndarray | None, np.ndarray]]:
        """(s_app, hog cosine) [n, m] of each pair (s_app None without a learned metric); the
        HOG of all pairs is converted and embedded in one pass (float16 -> float32 and small
        matrix products dominate otherwise)."""
        if not pairs:
            return []
        obs = [o for p in pairs for o in (p.a, p.b)]
        ends = np.cumsum([len(o) for o in obs])
        # copied row block by row block: np.concatenate is slower on strided views (the CAD
        # file's x is column-major)
        f = np.empty((ends[-1], obs[0].features.shape[1]),
                     np.result_type(*[o.features for o in obs]))
        for o, hi in zip(obs, ends):
            f[hi - len(o):hi] = o.features
        f = as_float32(f)
        e = embed(f, *self.scorer.embedding) if self.scorer.embedding is not None else None
        f /= np.maximum(np.linalg.norm(f, axis=1, keepdims=True), 1e-9)
        f_parts = np.split(f, ends[:-1])
        e_parts = np.split(e, ends[:-1]) if e is not None else None
        return [(e_parts[2 * k] @ e_parts[2 * k + 1].T if e_parts is not None else None,
                 f_parts[2 * k] @ f_parts[2 * k + 1].T) for k in range(len(pairs))]

    def prepare(self, pair: Pair):
        return self.prepare_many([pair])[0]

    def prepare_many(self, pairs: list[Pair]) -> list:
        scorers = [self.scorer_for(p) for p in pairs]
        reads = [k for k, s in enumerate(scorers) if s.uses_appearance]
        app = dict(zip(reads, self.appearance([pairs[k] for k in reads])))
        jobs = [(p, *app.get(k, (None, None)), s) for k, (p, s) in enumerate(zip(pairs, scorers))]
        if self.options["track"]:  # each pair starts from the answer before it: one at a time
            return [self.prepare_one(*job) for job in jobs]
        posed = [self.pose_stage(*job) for job in jobs]
        if len(posed) == 1:  # coid match's one pair: the same MLP products, less stacking
            return [self.finish(posed[0])]
        return [self.finish(q, p) for q, p in zip(posed, self.stacked_probabilities(posed))]

    def prepare_one(self, pair: Pair, s_app: np.ndarray | None, hog: np.ndarray | None,
                    scorer: PairScorer | None = None):
        return self.finish(self.pose_stage(pair, s_app, hog, scorer))

    def pose_stage(self, pair: Pair, s_app, hog, scorer: PairScorer | None = None) -> Posed:
        """Everything before the match probabilities: the pose hypotheses, the chosen pose
        (with ``gnss_hypotheses`` > 1, the chosen correction's probabilities too, ``q.p``)."""
        q = Posed(pair, s_app, hog, scorer or self.scorer)
        if q.empty:
            return q
        q.a, q.b = a, b = self.planes(pair)
        allowed = class_mask(pair)
        q.cues = cues = BoxCues.of(pair, self.options, world=self.variant == "gnss")
        gate = None
        if cues is not None:  # GNSS: the correction's rotation is near zero, gate before it
            allowed = allowed & (cues.gate() if self.variant == "gnss" else cues.size_ok)
            gate = None if self.variant == "gnss" else cues.hypothesis_gate
        prior = self.prior(pair)
        q.poses, q.p_rank = self.ranked_poses(a, b, allowed, s_app, prior, pair, q.scorer, gate)
        q.r, q.t, q.n_in = q.poses[0]
        q.ambiguous = bool(q.p_rank is not None and q.p_rank[0] < self.options["ambiguity"])
        if self.options["pose"] == "truth":
            q.r, q.t, q.n_in = self.true_pose(pair, a, b, q.r, q.t, q.n_in)
            q.ambiguous = False
        # several corrections are chosen among about no prior: a track's (coid-track) stands
        if self.variant == "gnss" and self.options["gnss_hypotheses"] > 1 \
                and self.options["pose"] == "estimate" and prior is None:
            q.r, q.t, q.n_in, q.p = self.chosen_correction(pair, a, b, allowed, s_app, q.hog,
                                                           q.scorer, cues)
        return q

    def stacked_probabilities(self, posed: list[Posed]) -> list:
        """``probabilities`` of each posed pair within the MLPs' range, the MLP run once per
        scorer and b-side size on the stacked candidates (the same products, row by row, as
        pair by pair); None for the others, which ``finish`` takes one at a time."""
        out, groups = [None] * len(posed), {}
        for k, q in enumerate(posed):
            if not q.empty and q.p is None and max(len(q.a), len(q.b)) <= TRAINED_OBJECTS \
                    and "view_out" not in q.scorer.features:  # view_out: one pair at a time
                groups.setdefault((id(q.scorer), len(q.b)), []).append(k)
        feats = {}
        for scorer_id in {key[0] for key in groups}:  # the features of all its pairs at once
            ks = [k for key, ks in groups.items() if key[0] == scorer_id for k in ks]
            items = [feature_inputs(q.pair, q.a, q.b, q.r, q.t, q.n_in, q.s_app, q.hog)
                     for q in (posed[k] for k in ks)]
            feats.update(zip(ks, padded_features(items, posed[ks[0]].scorer.features)))
        for ks in groups.values():
            p = posed[ks[0]].scorer.probability(np.concatenate([feats[k] for k in ks]))
            for k, part in zip(ks, np.split(p, np.cumsum([len(feats[k]) for k in ks])[:-1])):
                cues = posed[k].cues
                out[k] = part if cues is None else np.where(cues.gate(posed[k].r), part, 0.0)
        return out

    def finish(self, q: Posed, p: np.ndarray | None = None):
        """The prepared pair from its pose stage (and its probabilities, where computed)."""
        if q.empty:
            return np.zeros((len(q.pair.a), len(q.pair.b))), {}
        pair, a, b, r, t, scorer, cues = q.pair, q.a, q.b, q.r, q.t, q.scorer, q.cues
        if p is None:
            p = q.p
        if p is None:
            p = self.probabilities(pair, a, b, r, t, q.n_in, q.s_app, q.hog, scorer, cues)
        if q.ambiguous and self.options["prune_ambiguous"]:  # fewer, surer matches: those
            # probable under both near-tied poses
            p = np.minimum(p, self.probabilities(pair, a, b, *q.poses[1], q.s_app, q.hog,
                                                 scorer, cues))
        for _ in range(int(self.options["refine"])):
            i, j = assign(-logit(p), float(-logit(np.array(self.options["refine_p"]))))
            if len(i) < 2:
                break
            r, t = self.refit(a[i], b[j], p[i, j], r)
            p = self.probabilities(pair, a, b, r, t, len(i), q.s_app, q.hog, scorer, cues)
        if self.options["view_gate"]:
            p = np.where(in_other_view(pair, a, b, r, t, self.variant == "gnss", self.fovs(pair),
                                       self.options["view_margin_deg"]), p, 0.0)
        if self.options["class_p_min"]:
            p = class_shifted(p, pair.a.labels_or_zeros(), self.options["class_p_min"],
                              float(scorer.p_min))
        pose = pose_estimate(a, b, p, r, t, self.variant, scorer, q.poses, q.p_rank)
        if q.p_rank is not None:
            pose["ambiguous"] = q.ambiguous
            pose["rank_probability"] = float(q.p_rank[0])
        self.remember(pair, r, t, pose["n_matches"],
                      1.0 if q.p_rank is None else float(q.p_rank[0]))
        return p, {"relative_pose": pose}

    def chosen_correction(self, pair, a, b, allowed, s_app, hog, scorer, cues):
        """(R, t, n_inliers, p) of the GNSS correction, among ``gnss_hypotheses``, whose
        assignment sums the most log-odds beyond p_min (``gnss_pose``)."""
        c = self.options
        poses = translation_hypotheses(a, b, allowed, c["candidate_radius"], c["inlier"],
                                       c["prior_sigma"], int(c["gnss_hypotheses"]))
        h, p = best_by_assignment(poses, lambda r, t, n: self.probabilities(
            pair, a, b, r, t, n, s_app, hog, scorer, cues), float(scorer.p_min))
        return (*poses[h], p)

    def true_pose(self, pair: Pair, a, b, r, t, n_in):
        """The pose fit on the ground truth (diagnostics only); the estimate where it has too
        few true pairs to define one."""
        gt = pair.ground_truth()
        if len(gt) < (1 if self.variant == "gnss" else 2):
            return r, t, n_in
        r, t = self.refit(a[gt[:, 0]], b[gt[:, 1]], np.ones(len(gt)), r)
        return r, t, len(gt)

    def refit(self, a, b, w, r):
        if self.variant == "gnss":  # GNSS yaw is good to 0.2 deg: correct the translation only
            return r, (w[:, None] * (b - a @ r.T)).sum(0) / w.sum()
        return kabsch_2d(a, b, w)

    def decide(self, prepared, threshold: float) -> Matches:
        p, extra = prepared
        if p.size == 0:
            return Matches(np.zeros((0, 2), np.int64), np.zeros(0), p, extra)
        i, j = assign(-logit(p), float(-logit(np.array(threshold))))
        return Matches(np.stack([i, j], 1), p[i, j], p, extra)

    def pair_weights(self, prepared, threshold: float) -> np.ndarray:
        """The log-odds beyond p_min that ``decide``'s assignment sums."""
        return logit(prepared[0]) - logit(np.array(threshold))


class Posed:
    """A pair after ``CoidMatcher.pose_stage``: its pose (R, t, n_inliers) among the ranked
    ``poses`` (``p_rank`` their ranking probabilities, or None), its planes, box cues and
    appearance; ``empty`` where a side has no objects (nothing was computed)."""

    __slots__ = ("pair", "s_app", "hog", "scorer", "empty", "a", "b", "cues", "poses", "p_rank",
                 "r", "t", "n_in", "ambiguous", "p")

    def __init__(self, pair: Pair, s_app, hog, scorer: PairScorer):
        self.pair, self.s_app, self.hog, self.scorer = pair, s_app, hog, scorer
        self.empty = len(pair.a) == 0 or len(pair.b) == 0
        self.p = None  # probabilities the pose stage computed already (gnss_hypotheses)


class CoidNoGnssMatcher(CoidMatcher):
    name = "coid-nognss"
    variant = "nognss"
    needs_world = False
    takes_prior_pose = True
    # the learned re-ranking of 8 hypotheses, the two rankers blended, won out of fold and on
    # simulated follow-the-leader pairs (the model card, issue 15h)
    DEFAULTS = {**DEFAULTS, "hypotheses": 8, "ranker": "blend", "ranker_mlp_share": 0.95}


class CoidNoGnssTrackMatcher(CoidNoGnssMatcher):
    """coid-nognss over sequences: pairs of one run, fed in frame order, each start from the
    previous frame's own estimate (causal: never a later frame, never the ground truth)."""

    name = "coid-nognss-track"
    # every frame re-ranked by the two rankers blended (MLP share 0.9), the previous frame's
    # prior among its cues (the model card, issue 15's fourth round and 15h)
    DEFAULTS = {**DEFAULTS, "track": True, "hypotheses": 8, "ranker": "blend",
                "ranker_mlp_share": 0.9, "track_rerank": True, "pose_prior_weight": 4.0}


def feature_inputs(pair: Pair, a, b, r, t, n_in, s_app, hog) -> tuple:
    """What ``scorer.candidate_features`` reads of a pair after the pose (R, t)."""
    return (residuals(a, b, r, t), s_app, hog, pair.a.labels_or_zeros(),
            pair.b.labels_or_zeros(), np.linalg.norm(pair.a.bev, axis=1),
            np.linalg.norm(pair.b.bev, axis=1), n_in)


def class_shifted(p: np.ndarray, label_a: np.ndarray, class_p_min: dict, p_min: float):
    """p [n, m] with each row of a class in ``class_p_min`` moved by logit(p_min) -
    logit(its p_min): at threshold p_min it is then decided at its class's own."""
    shift = np.zeros(len(label_a))
    for code, name in CLASS_NAMES.items():
        if name in class_p_min:
            shift[label_a == code] = float(logit(np.array(p_min))
                                           - logit(np.array(float(class_p_min[name]))))
    return 1.0 / (1.0 + np.exp(-(logit(p) + shift[:, None])))


def track_key(pair: Pair) -> tuple:
    """What a track follows: the run, and in a scene of several agents the agent pair too
    (``meta['agent_id']``), so that two agent pairs of one run never share a track."""
    return pair.run, pair.a.meta.get("agent_id"), pair.b.meta.get("agent_id")


def has_features(obs: Observation) -> bool:
    return obs.features is not None and obs.features.ndim == 2 and obs.features.shape[1] > 0
