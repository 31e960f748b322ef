"""Box cues: where both sides of a pair have 3D boxes, their yaw and size rule candidates out.

- Size: a candidate (i, j) whose boxes differ by more than ``box_size_tol`` in the log of any
  full size (length, width, height) is not the same object. A gate, independent of the pose.
- Relative yaw: under a rigid hypothesis rotating a's plane by theta onto b's, a true candidate's
  headings differ by theta. Detectors confuse a box's front and back (the box is symmetric under
  a half turn), so the difference is taken modulo pi; a box not clearly longer than wide (a
  person, 0.35 x 0.5 m) has no usable heading and is never gated by yaw.
  With GNSS the hypothesis is the world-frame correction, whose rotation is near zero: the
  headings are compared in the world, through each side's GNSS pose.

Without boxes on both sides (or with ``box_cues`` "off") nothing changes: every gate is None.
"""

from __future__ import annotations

import numpy as np

from coid.data.types import Pair, bev_basis, yaw_of

DEFAULTS = {
    "box_cues": "auto",  # "auto": use the boxes where both sides have them; "off": never
    # chosen out of fold on simulated development sets at two box-noise levels (model card)
    "box_yaw_tol_deg": 45.0,  # |relative-yaw residual| allowed, modulo 180 deg
    "box_size_tol": 1.5,  # |log size ratio| allowed, per dimension
}
CHOICES = {"box_cues": ("auto", "off")}
ELONGATED = 1.3  # length / width above which a box's heading means something


def _wrap_half_turn(x: np.ndarray) -> np.ndarray:
    """Angles wrapped to [-pi/2, pi/2): a heading taken modulo a half turn."""
    return (x + np.pi / 2) % np.pi - np.pi / 2


def world_heading(obs, heading: np.ndarray) -> np.ndarray:
    """[n] world-frame yaw of bird's-eye headings [n], through the observation's GNSS pose."""
    d = np.stack([np.cos(heading), np.sin(heading), np.zeros_like(heading)], 1)
    w = d @ bev_basis(obs.frame) @ np.asarray(obs.gnss_pose, np.float64)[:3, :3].T
    return np.arctan2(w[:, 1], w[:, 0])


class BoxCues:
    """The box gates of one pair (``of`` gives None where they do not apply).

    Attributes:
        size_ok: [n, m] bool, sizes agree.
        dyaw: [n, m] heading of b's box minus a's, radians (bird's-eye planes; with ``world``,
            world yaws), or None where the world yaw is unknown (no GNSS pose).
        oriented: [n, m] bool, both boxes carry a heading.
    """

    def __init__(self, pair: Pair, options: dict, world: bool):
        a, b = pair.a, pair.b
        la, lb = np.log(np.maximum(a.box_size, 1e-3)), np.log(np.maximum(b.box_size, 1e-3))
        self.size_ok = (np.abs(la[:, None] - lb[None]) <= options["box_size_tol"]).all(2)
        ha, hb = a.heading, b.heading
        self.dyaw = None
        if world and a.gnss_pose is not None and b.gnss_pose is not None:
            ha, hb = world_heading(a, ha), world_heading(b, hb)
        elif world:
            return
        self.dyaw = hb[None, :] - ha[:, None]
        elong = lambda o: o.box_size[:, 0] > ELONGATED * o.box_size[:, 1]  # noqa: E731
        self.oriented = elong(a)[:, None] & elong(b)[None, :]
        self.tol = np.radians(options["box_yaw_tol_deg"])

    @classmethod
    def of(cls, pair: Pair, options: dict, world: bool) -> BoxCues | None:
        if options.get("box_cues", "off") == "off" or not (pair.a.has_boxes and pair.b.has_boxes):
            return None
        return cls(pair, options, world)

    def yaw_ok(self, theta) -> np.ndarray:
        """[n, m] (or [H, n, m] for rotations theta [H]) bool: the headings agree with a rotation
        of theta radians, modulo a half turn."""
        if self.dyaw is None:
            return np.ones(self.size_ok.shape, bool)
        theta = np.asarray(theta, np.float64)
        res = _wrap_half_turn(self.dyaw - theta[..., None, None])
        return (np.abs(res) <= self.tol) | ~self.oriented

    def gate(self, r=None) -> np.ndarray:
        """[n, m] bool: the candidates both cues allow under rotation R [2, 2] (None: zero)."""
        theta = 0.0 if r is None else yaw_of(r)
        return self.size_ok & self.yaw_ok(theta)

    def hypothesis_gate(self, rs: np.ndarray) -> np.ndarray:
        """[H, n, m] bool gates of rotations rs [H, 2, 2] (the 2-point hypotheses)."""
        return self.size_ok[None] & self.yaw_ok(np.arctan2(rs[:, 1, 0], rs[:, 0, 0]))
