"""coid: correspondence identification between connected vehicles' observations.

The integrator's names, imported on first use so that ``import coid`` stays numpy-only:

- ``coid.match(obs_a, obs_b, method=None, ...)``: correspondences between two observations
  (``coid.api.match``);
- ``coid.match_many([obs_1, ..., obs_N], method=None, ...)``: one identity per physical object
  across N agents, cycle-consistent (``coid.api.match_many``);
- ``coid.observe(rgb, depth, detections, intrinsics, camera_to_world)``: an Observation from a
  camera frame and any detector's boxes (``coid.observation.camera.observe``);
- ``coid.observation_from_dict(d)``: an Observation from the JSON schema of ``coid.api``.

The matchers live in ``coid.matchers``; the function ``coid.match`` is not a package.
"""

__all__ = ["match", "match_many", "observation_from_dict", "observe"]


def __getattr__(name):
    if name in ("match", "match_many", "observation_from_dict"):
        from coid import api

        return getattr(api, name)
    if name == "observe":
        from coid.observation.camera import observe

        return observe
    raise AttributeError(f"module 'coid' has no attribute {name!r}")
