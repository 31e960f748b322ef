"""``coid-track``: ``coid`` over sequences, the world x-y correction filtered over a run's frames.

The correction that GNSS needs (the two receivers' errors, differenced) drifts slowly on a real
receiver. A constant-velocity Kalman filter per run, over (t_x, t_y) and their rates, predicts
each frame's correction from the frames before it; the prediction replaces ``coid``'s weak
zero-mean prior on the correction (the consensus is searched around the predicted correction,
penalised by its predictive spread), and the frame's own estimate then updates the filter.
Causal: a frame's answer depends on its run's earlier frames only, fed in frame order; a gap of
more than ``track_max_gap`` frames (or a frame out of order) starts the track afresh. Yaw is not
filtered: ``coid`` corrects translation only (GNSS yaw is good to 0.2 deg).

Options: ``process_sigma`` (m per frame^1.5: the white acceleration of the correction),
``measurement_sigma`` (m: one frame's estimate about the filtered correction). The defaults and
why are in the model card ``checkpoints/pose.md``.
"""

from __future__ import annotations

import numpy as np

from coid.data.types import Pair
from coid.matchers.coid import DEFAULTS, CoidMatcher, track_key
from coid.matchers.registration import translation_consensus


def cv_model(dt: float, q: float) -> tuple[np.ndarray, np.ndarray]:
    """(F [4, 4], Q [4, 4]) of a constant-velocity model over (x, y, v_x, v_y), ``dt`` frames."""
    eye = np.eye(2)
    f = np.block([[eye, dt * eye], [np.zeros((2, 2)), eye]])
    g = np.array([[dt ** 3 / 3, dt ** 2 / 2], [dt ** 2 / 2, dt]]) * q ** 2
    return f, np.kron(g, eye)


class CorrectionFilter:
    """One run's Kalman filter over the world x-y correction."""

    H = np.hstack([np.eye(2), np.zeros((2, 2))])

    def __init__(self, frame: int, z: np.ndarray, q: float, r: float):
        self.frame, self.q, self.r = frame, q, r
        self.x = np.concatenate([z, np.zeros(2)])
        # the rate is unknown at first: as wide as a correction itself
        self.p = np.diag([r ** 2, r ** 2, r ** 2, r ** 2])

    def predict(self, frame: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(x, P) at ``frame``, and the predicted measurement's covariance S [2, 2]."""
        f, qm = cv_model(float(frame - self.frame), self.q)
        x, p = f @ self.x, f @ self.p @ f.T + qm
        return x, p, self.H @ p @ self.H.T + self.r ** 2 * np.eye(2)

    def update(self, frame: int, z: np.ndarray) -> None:
        x, p, s = self.predict(frame)
        k = p @ self.H.T @ np.linalg.inv(s)
        self.x = x + k @ (z - self.H @ x)
        self.p = (np.eye(4) - k @ self.H) @ p
        self.frame = frame


class CoidTrackMatcher(CoidMatcher):
    name = "coid-track"
    DEFAULTS = {**DEFAULTS, "track": True, "process_sigma": 0.2, "measurement_sigma": 4.0}

    def __init__(self, threshold: float | None = None, checkpoint: str | None = None, **options):
        super().__init__(threshold, checkpoint, **options)
        self._filters: dict[tuple, CorrectionFilter] = {}

    def with_options(self, **options) -> CoidTrackMatcher:
        new = super().with_options(**options)
        new._filters = {}
        return new

    def _filter(self, pair: Pair) -> CorrectionFilter | None:
        """This run's filter where it may predict this frame (tracking, a short forward gap)."""
        if not self.options["track"] or not str(pair.frame).isdigit():
            return None
        kf = self._filters.get(track_key(pair))
        gap = int(pair.frame) - kf.frame if kf else None
        return kf if gap is not None and 0 < gap <= self.options["track_max_gap"] else None

    def prior(self, pair: Pair):
        """(predicted correction [2], its spread in metres), or None: coid's own prior."""
        kf = self._filter(pair)
        if kf is None:
            return None
        x, _, s = kf.predict(int(pair.frame))
        return x[:2], float(np.sqrt(np.trace(s) / 2))

    def ranked_poses(self, a, b, allowed, s_app, prior=None, pair=None, scorer=None, gate=None):
        """coid's poses where the filter predicts nothing; else the one correction found about
        the prediction (the GNSS variant ranks no hypotheses, so there is nothing to re-rank)."""
        if prior is None:
            return super().ranked_poses(a, b, allowed, s_app, None, pair, scorer, gate)
        mu, sigma = prior
        c = self.options
        r, t, n_in = translation_consensus(a + mu, b, allowed, c["candidate_radius"], c["inlier"],
                                           sigma)
        return [(r, r @ mu + t, n_in)], None

    def remember(self, pair: Pair, r, t, n_matches: int, confidence: float = 1.0) -> None:
        if not self.options["track"] or not str(pair.frame).isdigit() or n_matches < 2:
            return
        frame, z = int(pair.frame), np.asarray(t, np.float64)
        kf = self._filter(pair)
        if kf is None:
            self._filters[track_key(pair)] = CorrectionFilter(
                frame, z, self.options["process_sigma"], self.options["measurement_sigma"])
        else:
            kf.update(frame, z)
