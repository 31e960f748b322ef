"""coid: correspondence identification between connected vehicles' observations.

The integrator's names, imported on first use so that ``import coid`` stays numpy-only:

- ``coid.match(obs_a, obs_b, method=None, ...)``: correspondences between two observations
  (``coid.api.match``);
- ``coid.match_many([obs_1, ..., obs_N], method=None, ...)``: one identity per physical object
  across N agents, cycle-consistent (``coid.api.match_many``);
- ``coid.observe(rgb, depth, detections, intrinsics, camera_to_world)``: an Observation from a
  camera frame and any detector's boxes (``coid.observation.camera.observe``);
- ``coid.observe_boxes(boxes, frame, gnss_pose=None, labels=None)``: an Observation from any 3D
  detector's boxes ``x, y, z, l, w, h, yaw`` (``coid.observation.boxes.observe_boxes``);
- ``coid.observation_from_dict(d)``: an Observation from the JSON schema of ``coid.api``.

The matchers live in ``coid.matchers``; the function ``coid.match`` is not a package.
"""

__all__ = ["match", "match_many", "observation_from_dict", "observe", "observe_boxes"]


def __getattr__(name):
    if name in ("match", "match_many", "observation_from_dict"):
        from coid import api

        return getattr(api, name)
    if name == "observe":
        from coid.observation.camera import observe

        return observe
    if name == "observe_boxes":
        from coid.observation.boxes import observe_boxes

        return observe_boxes
    raise AttributeError(f"module 'coid' has no attribute {name!r}")
