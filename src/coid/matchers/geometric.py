"""Learning-free matchers: the baselines every learned method is compared with.

- ``gnss``: world x-y distance through each vehicle's GNSS pose.
- ``hog``: appearance cosine distance.
- ``gnss-consensus``: per pair, the rigid correction that the most class-consistent candidate
  matches support, then the corrected distances, class mismatches forbidden.
- ``geometric-nognss``: no GNSS; the relative pose from the camera-frame bird's-eye positions by
  2-point rigid hypotheses, then the distances.

Where both sides have 3D boxes, ``gnss``, ``gnss-consensus`` and ``geometric-nognss`` also gate
candidates by box size and relative yaw (``boxcues``; option ``box_cues``).

Stored default gates are the values fit on the CAD validation runs 069-083 (``coid evaluate
cad-val.npz --method NAME --runs 084-087 --calibrate-runs 069-083`` prints them); options were
chosen there too, never on the runs a figure is reported on.
"""

from __future__ import annotations

import numpy as np

from coid.data.types import Pair, yaw_of
from coid.matchers import boxcues
from coid.matchers.base import CostMatcher
from coid.matchers.boxcues import BoxCues
from coid.matchers.registration import residuals, rigid_two_point, translation_consensus
from coid.matchers.scorer import cosine


def class_mask(pair: Pair) -> np.ndarray:
    """[n, m] True where the two detections' class labels agree (all True without labels)."""
    if pair.a.label is None or pair.b.label is None:
        return np.ones((len(pair.a), len(pair.b)), bool)
    return pair.a.label[:, None] == pair.b.label[None, :]


def distances(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.linalg.norm(a[:, None, :] - b[None, :, :], axis=2)


def pose_extra(r: np.ndarray, t: np.ndarray, n_inliers: int, frame: str) -> dict:
    """The estimated pose in the keys coid's matchers use (``n_matches``: the one-to-one inliers
    it was refit on)."""
    return {"relative_pose": {"frame": frame,
                              "yaw_deg": float(np.degrees(yaw_of(r))),
                              "t": [float(t[0]), float(t[1])], "n_matches": int(n_inliers)}}


class GnssMatcher(CostMatcher):
    name = "gnss"
    default_threshold = 7.75
    needs_world = True
    DEFAULTS = {**CostMatcher.DEFAULTS, **boxcues.DEFAULTS}
    CHOICES = {**CostMatcher.CHOICES, **boxcues.CHOICES}

    def cost(self, pair):
        cost = distances(pair.a.world_xy.astype(np.float64), pair.b.world_xy.astype(np.float64))
        cues = BoxCues.of(pair, self.options, world=True)
        return (cost if cues is None else np.where(cues.gate(), cost, np.inf)), {}

    def grid(self):
        return np.arange(0.5, 10.01, 0.25)


class HogMatcher(CostMatcher):
    name = "hog"
    threshold_label = "gate (HOG cosine distance)"
    default_threshold = 0.38
    needs_features = True

    def cost(self, pair):
        return (1.0 - cosine(pair.a.features, pair.b.features)).astype(np.float64), {}

    def grid(self):
        return np.arange(0.02, 1.001, 0.02)


class GnssConsensusMatcher(CostMatcher):
    """Options: ``candidate_radius`` (m), ``inlier`` (m), ``prior_sigma`` (m), ``rotate`` (also
    fit yaw)."""

    uses_labels = True
    name = "gnss-consensus"
    default_threshold = 3.4
    needs_world = True
    DEFAULTS = {**CostMatcher.DEFAULTS, "candidate_radius": 8.0, "inlier": 3.0,
                "prior_sigma": 6.0, "rotate": False, **boxcues.DEFAULTS}
    CHOICES = {**CostMatcher.CHOICES, **boxcues.CHOICES}

    def cost(self, pair):
        a = pair.a.world_xy.astype(np.float64)
        b = pair.b.world_xy.astype(np.float64)
        allowed = class_mask(pair)
        cues = BoxCues.of(pair, self.options, world=True)
        if cues is not None:  # the correction's rotation is near zero: gate once, before it
            allowed = allowed & cues.gate()
        r, t, n_in = translation_consensus(
            a, b, allowed, candidate_radius=self.options["candidate_radius"],
            inlier=self.options["inlier"], prior_sigma=self.options["prior_sigma"],
            rotate=self.options["rotate"])
        cost = np.where(allowed, residuals(a, b, r, t), np.inf)
        return cost, pose_extra(r, t, n_in, "world x-y correction")

    def grid(self):
        return np.arange(0.2, 5.01, 0.1)


class GeometricNoGnssMatcher(CostMatcher):
    """Options: ``inlier`` (m), ``length_tol`` (m)."""

    uses_labels = True
    name = "geometric-nognss"
    default_threshold = 3.7
    DEFAULTS = {**CostMatcher.DEFAULTS, "inlier": 3.0, "length_tol": 1.5, **boxcues.DEFAULTS}
    CHOICES = {**CostMatcher.CHOICES, **boxcues.CHOICES}

    def cost(self, pair):
        a = pair.a.bev.astype(np.float64)
        b = pair.b.bev.astype(np.float64)
        allowed = class_mask(pair)
        cues = BoxCues.of(pair, self.options, world=False)
        gate = None
        if cues is not None:
            allowed, gate = allowed & cues.size_ok, cues.hypothesis_gate
        r, t, n_in = rigid_two_point(a, b, allowed, inlier=self.options["inlier"],
                                     length_tol=self.options["length_tol"], gate=gate)
        if cues is not None:
            allowed = allowed & cues.gate(r)
        cost = np.where(allowed, residuals(a, b, r, t), np.inf)
        return cost, pose_extra(r, t, n_in, "bird's-eye a -> b")

    def grid(self):
        return np.arange(0.2, 6.01, 0.1)
