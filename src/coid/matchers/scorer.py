"""coid's learned parts, small enough to run in numpy at thousands of pairs per second.

- ``embed``: a learned linear metric on the 900-d HOG, L2-normalised: appearance similarity
  s_app = <e_i, e'_j> (trained contrastively on true pairs, see ``coid.train.coid_fit``).
- ``PairScorer``: an MLP giving the probability that candidate (i, j) is a true correspondence,
  from the candidate's geometry after relative-pose alignment and its appearance (``FEATURES``).

Weights live in one ``.npz`` (``coid/checkpoints/coid.npz`` is shipped), loaded without torch.
"""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np

from coid.data.types import DataError
from coid.matchers.pose_cues import Ranker

FEATURES = ("residual", "residual_norm", "row_margin", "col_margin", "s_app", "hog_cos",
            "same_class", "person_a", "large_a", "range_a", "range_b", "n_inliers", "n_a", "n_b")
COMPLETE = "meta"  # written last by coid fit-coid: a file without it was never finished
LARGE = (5, 7)  # bus, truck: their visible centres move most between viewpoints


# every float16 bit pattern's float32 value: a table look-up converts about twice as fast as
# numpy's astype, exactly (the HOG features arrive as float16)
_HALF_TO_SINGLE = np.arange(65536, dtype=np.uint16).view(np.float16).astype(np.float32)


def as_float32(features: np.ndarray) -> np.ndarray:
    """float16 (or any) [n, d] -> float32, exactly."""
    if features.dtype == np.float16:
        return np.take(_HALF_TO_SINGLE, features.view(np.uint16))
    return features.astype(np.float32, copy=False)


def embed(features: np.ndarray, w: np.ndarray, b: np.ndarray) -> np.ndarray:
    """[n, d] HOG -> [n, k] unit-norm embeddings."""
    e = features.astype(np.float32, copy=False) @ w + b
    return e / np.maximum(np.linalg.norm(e, axis=1, keepdims=True), 1e-9)


def cosine(fa: np.ndarray, fb: np.ndarray) -> np.ndarray:
    fa = fa.astype(np.float32, copy=False)
    fb = fb.astype(np.float32, copy=False)
    fa = fa / np.maximum(np.linalg.norm(fa, axis=1, keepdims=True), 1e-9)
    fb = fb / np.maximum(np.linalg.norm(fb, axis=1, keepdims=True), 1e-9)
    return fa @ fb.T


APPEARANCE = ("s_app", "hog_cos")  # the features that need HOG on both sides
# read only by weights that name them (not fit by default): degrees by which the pose puts the
# candidate's a-object outside b's view or its b-object outside a's (``view_gate.view_excess``)
OPTIONAL = ("view_out",)


def candidate_features(res, s_app, hog_cos, label_a, label_b, range_a, range_b, n_inliers,
                       names=FEATURES, sizes=None, view_out=None):
    """[..., n, m, F] features of every candidate (i, j), those of ``names`` in that order.

    res: [..., n, m] bird's-eye residual after alignment (m); range_*: [..., n], [..., m]
    distance from each camera; s_app, hog_cos: [..., n, m], or None where ``names`` holds
    neither (geometry-only scorers); n_inliers: a number or [...]. A leading batch of pairs
    padded to one n and m (``padded_features``) passes its own sizes (n_k [...], m_k [...]).
    view_out: [..., n, m], or None where ``names`` does not hold it.
    """
    n, m = res.shape[-2:]
    n_a, n_b = (n, m) if sizes is None else (_each(sizes[0]), _each(sizes[1]))
    big = 1e3
    r = np.minimum(res, big)
    if set(names) & {"row_margin", "col_margin"}:
        # distance to the best *other* partner: small margins mean ambiguity (look-alikes near)
        sorted_row = np.sort(r, axis=-1)
        sorted_col = np.sort(r, axis=-2)
        second_row = np.where(r <= sorted_row[..., :1], sorted_row[..., 1:2] if m > 1 else big,
                              sorted_row[..., :1])
        second_col = np.where(r <= sorted_col[..., :1, :],
                              sorted_col[..., 1:2, :] if n > 1 else big, sorted_col[..., :1, :])
    ra, rb = range_a[..., :, None], range_b[..., None, :]
    la, lb = label_a[..., :, None], label_b[..., None, :]
    make = {"residual": lambda: r,
            "residual_norm": lambda: r / np.sqrt(0.5 ** 2 + (0.03 * np.maximum(ra, rb)) ** 2),
            "row_margin": lambda: np.minimum(second_row - r, 20.0),
            "col_margin": lambda: np.minimum(second_col - r, 20.0),
            "s_app": lambda: s_app, "hog_cos": lambda: hog_cos,
            "same_class": lambda: la == lb, "person_a": lambda: la == 0,
            "large_a": lambda: (la == LARGE[0]) | (la == LARGE[1]),
            "range_a": lambda: ra / 50, "range_b": lambda: rb / 50,
            "n_inliers": lambda: _each(n_inliers) / 10, "n_a": lambda: n_a / 10,
            "n_b": lambda: n_b / 10, "view_out": lambda: view_out / 30}
    # each feature written straight into the float32 array, broadcast over (i, j): the values
    # of stacking float64 [n, m] planes and casting, without the planes
    out = np.empty(r.shape + (len(names),), np.float32)
    for k, f in enumerate(names):
        out[..., k] = make[f]()
    return out


def _each(v):
    """A number, or one per pair [...], broadcast over a pair's candidates (i, j)."""
    return np.asarray(v)[..., None, None]


def padded_features(items: list[tuple], names=FEATURES) -> list[np.ndarray]:
    """``candidate_features`` of many pairs at once, each [n_k, m_k, F] with the values it has
    alone: the pairs are padded to one n and m, residuals beyond the cap (1e3 m, which no
    margin reads past) and nothing elsewhere, and every operation is elementwise or a sort
    along one pair's row or column. items: (res, s_app, hog_cos, label_a, label_b, range_a,
    range_b, n_inliers) per pair, as ``candidate_features`` takes them."""
    kinds = {tuple(None if x is None else x.dtype for x in it[:7]) for it in items}
    if len(kinds) != 1:  # one dtype per input, or the padded arithmetic would differ
        return [candidate_features(*it, names) for it in items]
    kind = kinds.pop()
    sizes = np.array([it[0].shape for it in items]).reshape(-1, 2)
    n, m = sizes.max(0)
    res = np.full((len(items), n, m), 1e3, kind[0])
    app = [None if kind[k] is None else np.zeros((len(items), n, m), kind[k]) for k in (1, 2)]
    la, lb = np.full((len(items), n), -1, np.int64), np.full((len(items), m), -1, np.int64)
    ra, rb = np.zeros((len(items), n), kind[5]), np.zeros((len(items), m), kind[6])
    for k, (r, s, h, label_a, label_b, range_a, range_b, _) in enumerate(items):
        i, j = r.shape
        res[k, :i, :j] = r
        for dst, src in zip(app, (s, h)):
            if dst is not None:
                dst[k, :i, :j] = src
        la[k, :i], lb[k, :j], ra[k, :i], rb[k, :j] = label_a, label_b, range_a, range_b
    out = candidate_features(res, *app, la, lb, ra, rb, np.array([it[7] for it in items]),
                             names, sizes=(sizes[:, 0], sizes[:, 1]))
    return [out[k, :i, :j] for k, (i, j) in enumerate(sizes)]


def read_weights(path: Path) -> dict:
    """The arrays of a coid weights file, refused in one line where it is unreadable or was
    never finished (no ``meta``, the completeness marker)."""
    if not path.is_file():
        raise DataError(f"{path}: no such weights file")
    try:
        with np.load(path, allow_pickle=False) as z:
            w = {k: z[k] for k in z.files}
    except (zipfile.BadZipFile, EOFError, OSError, ValueError) as e:
        raise DataError(f"{path}: not a readable coid weights file ({type(e).__name__}: {e})") \
            from None
    if COMPLETE not in w and any(k.endswith("_n_layers") for k in w):
        raise DataError(f"{path}: an unfinished coid weights file (no '{COMPLETE}' record: the "
                        "fit that wrote it was stopped); fit it again with coid fit-coid")
    return w


class PairScorer:
    """Weights of one variant (``gnss`` or ``nognss``) from a coid weights file.

    ``probability(feats)`` maps [..., F] candidate features to (0, 1), F those of ``features``
    (all of ``FEATURES`` where the file names none; a geometry-only file, fit with
    ``--drop-feature s_app --drop-feature hog_cos``, reads neither appearance feature);
    ``embedding`` is the shared HOG metric, or None where no feature reads it; ``p_min`` the
    decision threshold fit with the weights (on training runs).
    """

    def __init__(self, variant: str, path: str | Path | dict):
        self.path = Path(path) if not isinstance(path, dict) else Path("<memory>")
        w = path if isinstance(path, dict) else read_weights(self.path)
        pre = f"{variant}_"
        need = [pre + "feat_mu", pre + "feat_sd", pre + "n_layers"]
        if any(k not in w for k in need):
            missing = ", ".join(k for k in need if k not in w)
            raise DataError(f"{self.path}: not a coid weights file (no {missing}); "
                            "a network's checkpoint goes with its own method")
        self.features = (tuple(str(f) for f in w[pre + "features"]) if pre + "features" in w
                         else FEATURES)
        self.embedding = (w["emb_w"], w["emb_b"]) if "emb_w" in w else None
        self.uses_appearance = any(f in APPEARANCE for f in self.features)
        self.mu, self.sd = w[pre + "feat_mu"], w[pre + "feat_sd"]
        self.layers = [(w[f"{pre}w{i}"], w[f"{pre}b{i}"]) for i in range(int(w[pre + "n_layers"]))]
        self.p_min = float(w[pre + "p_min"]) if pre + "p_min" in w else 0.5
        # no GNSS: the learned re-ranking of pose hypotheses (``pose_cues``), where fit
        self.rank = Ranker.of(w, pre)
        self.rank_mlp = Ranker.of(w, pre, "mlp")
        # tracking: the linear track ranker on pose_cues.PRIOR_CUES (option pose_prior learned)
        self.track_rank = Ranker.of(w, pre + "track_")
        # the factors that make the pose's residual-based spread cover ~68 % of held-out errors
        self.t_std_scale = (w[pre + "t_std_scale"].astype(np.float64)
                            if pre + "t_std_scale" in w else np.ones(2))
        self.yaw_std_scale = float(w[pre + "yaw_std_scale"]) if pre + "yaw_std_scale" in w \
            else 1.0
        # [x, z, yaw]: where the pose was chosen among ranked hypotheses, the residual spread's
        # factors (absent: the ones above) and the hypotheses' disagreement's (absent: 0)
        self.ranked_std_scale = (w[pre + "ranked_std_scale"].astype(np.float64)
                                 if pre + "ranked_std_scale" in w
                                 else np.array([*self.t_std_scale, self.yaw_std_scale]))
        self.rank_std_scale = (w[pre + "rank_std_scale"].astype(np.float64)
                               if pre + "rank_std_scale" in w else np.zeros(3))
        self.meta = str(w["meta"]) if "meta" in w else ""

    def logit(self, feats: np.ndarray) -> np.ndarray:
        h = (feats - self.mu) / self.sd
        for k, (w, b) in enumerate(self.layers):
            h = h @ w + b
            if k < len(self.layers) - 1:
                h = np.maximum(h, 0.0)
        return h[..., 0]

    def probability(self, feats: np.ndarray) -> np.ndarray:
        return 1.0 / (1.0 + np.exp(-np.clip(self.logit(feats), -30, 30)))
