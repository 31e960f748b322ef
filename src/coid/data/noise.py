"""The noise studies' data: perturbed copies of an evenly spaced subset of a pair set.

Depth noise moves each object along its camera ray and carries it to the world through the
graph's camera pose; GNSS noise gives every vehicle a fresh rigid pose error after the recorded
relative error is removed (``perturb``). Each set is made once and shared by every method.
"""

from __future__ import annotations

import copy

import numpy as np

from coid.data import perturb
from coid.data.npz import PairSet, to_arrays


def subset(data: PairSet, max_pairs: int) -> PairSet:
    """Evenly spaced pairs of ``data`` (every run keeps its share), or all of them."""
    if not max_pairs or len(data) <= max_pairs:
        return data
    pos = np.unique(np.linspace(0, len(data) - 1, max_pairs).round().astype(np.int64))
    view = copy.copy(data)
    view.index = data.index[pos]
    return view


class NoiseSets:
    """``depth[σ]`` and ``gnss[σ]``: the perturbed copies of ``sub`` at each level (the GNSS
    ones only where the data has world positions and a reference to remove the recorded error
    with); ``notes`` says how the poses and the reference were found."""

    def __init__(self, sub: PairSet, depth_levels, gnss_levels, yaw_deg_per_m: float,
                 seed: int = 0):
        self.arrays = to_arrays(sub)
        self.source = f"{sub.source} (sweep subset)"
        self.notes = {}
        n = len(self.arrays["pos"])
        self.has_world = "pos_world" in self.arrays
        self.depth, self.gnss = {}, {}
        if self.has_world:
            poses = perturb.camera_poses(self.arrays)
            self.notes["pose_resid"] = float(poses[2].max()) if len(poses[2]) else 0.0
            self.notes["pose_source"] = ("stored GNSS poses" if "gnss_pose" in self.arrays
                                         else "orthogonal Procrustes fit of pos onto pos_world")
        else:
            poses = None
        eps = perturb.depth_normals(n, seed)
        for s in depth_levels:
            self.depth[s] = self._set(perturb.add_depth_noise(self.arrays, s, eps, poses))
        if self.has_world and ("pos_world_clean" in self.arrays or "actor_id" in self.arrays):
            ref, how = perturb.gnss_reference(self.arrays)
            self.notes["gnss_reference"] = how
            centres = perturb.camera_poses(ref)[1]
            z = perturb.gnss_normals(len(ref["graph_ptr"]) - 1, seed)
            for s in gnss_levels:
                self.gnss[s] = self._set(perturb.add_gnss_noise(
                    ref, s, s * yaw_deg_per_m, z, centres))

    def _set(self, arrays) -> PairSet:
        return PairSet(arrays, self.source, feature_dim=None)
