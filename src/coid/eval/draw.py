"""The one way a pair's two sensor views are drawn, for ``coid view`` and the report's
qualitative figures: each view's rendered frame (or a blank canvas of the camera's size), its
objects at their pixel positions (a LiDAR's as a 360° panorama), and correspondence lines from
one view to the other; and the boxes' bird's-eye footprints for the bird's-eye plot.
"""

from __future__ import annotations

import numpy as np

from coid.data.types import CLASS_NAMES, Pair, bev_basis

CANVAS = (1920, 1080)  # the CAD cameras' size, for data that stores no frame
RIGHT, WRONG, MISSED = "#1a9e1a", "#d62728", "#ff9f1c"


def pixels(obs, w: int, h: int) -> np.ndarray:
    """[n, 2] the stored pixel centres, else a 120° pinhole projection of a camera's positions,
    or a LiDAR's all round: a cylindrical panorama, straight ahead at the centre, behind at the
    edges, w / 2π pixels per radian both ways."""
    if obs.pix is not None:
        return obs.pix
    if obs.frame == "lidar":
        u, v, up = (obs.pos @ bev_basis(obs.frame).T).T
        per_rad = w / (2 * np.pi)
        return np.stack([w / 2 + per_rad * np.arctan2(u, v),
                         h / 2 - per_rad * np.arctan2(up, np.hypot(u, v))], 1)
    f = (w / 2) / np.tan(np.radians(60))
    z = np.maximum(obs.pos[:, 2], 0.1)
    return np.stack([w / 2 + f * obs.pos[:, 0] / z, h / 2 + f * obs.pos[:, 1] / z], 1)


def footprints(obs, world: bool) -> np.ndarray | None:
    """[n, 4, 2] the corners of each box's bird's-eye footprint (length along its heading): in
    the sensor's bird's-eye plane (u, v), or with ``world`` in world x-y through the GNSS pose.
    None where the observation has no boxes, or for ``world`` no GNSS pose."""
    if not obs.has_boxes or (world and (obs.gnss_pose is None or obs.pos_world is None)):
        return None
    heading = obs.heading
    half = np.asarray(obs.box_size, np.float64)[:, None, :2] / 2 * \
        np.array([[1, 1], [1, -1], [-1, -1], [-1, 1]], np.float64)[None]
    c, s = np.cos(heading)[:, None], np.sin(heading)[:, None]
    off = np.stack([c * half[..., 0] - s * half[..., 1], s * half[..., 0] + c * half[..., 1]], -1)
    if not world:
        return obs.bev[:, None].astype(np.float64) + off
    # the bird's-eye axes (u, v) in the world plane, for a level sensor
    to_world = (np.asarray(obs.gnss_pose, np.float64)[:3, :3] @ bev_basis(obs.frame).T)[:2, :2]
    return obs.world_xy[:, None].astype(np.float64) + off @ to_world.T


def match_lines(pred, gt, missed: bool = True) -> list[tuple[int, int, str, str]]:
    """(i, j, colour, linestyle) of each predicted match, green when a true correspondence and
    red when not, and (with ``missed``) orange dashed for each true one not predicted."""
    truth = {(int(i), int(j)) for i, j in gt}
    pred = [(int(i), int(j)) for i, j in pred]
    lines = [(i, j, RIGHT if (i, j) in truth else WRONG, "-") for i, j in pred]
    if missed:
        found = set(pred)
        lines += [(i, j, MISSED, "--") for i, j in sorted(truth) if (i, j) not in found]
    return lines


def two_views(fig, axes, pair: Pair, images=(None, None), lines=(), matched=None,
              labels: str = "index", size=CANVAS) -> list[tuple[int, int, bool]]:
    """Draw vehicle a's view on ``axes[0]`` and b's on ``axes[1]``.

    Args:
        images: a path of each side's rendered frame, or None for a blank canvas of ``size``.
        lines: (i, j, colour, linestyle) of each line from a's object i to b's object j.
        matched: (a's matched indices, b's) to draw filled, the others hollow; None draws every
            object as a cross.
        labels: "index" (each object's row) or "class" (its class name) beside each object.

    Returns each side's (width, height, whether a rendered frame was drawn), for titles.
    """
    import matplotlib.pyplot as plt
    from matplotlib.patches import ConnectionPatch

    out, pix = [], []
    for k, (ax, obs, img) in enumerate(zip(axes, (pair.a, pair.b), images)):
        w, h = size
        if img is not None:
            frame = plt.imread(img)
            ax.imshow(frame)
            h, w = frame.shape[:2]
        else:
            ax.set_facecolor("0.93")
            ax.set_aspect("equal")
        ax.set_xlim(0, w)
        ax.set_ylim(h, 0)
        ax.set_xticks([])
        ax.set_yticks([])
        p = pixels(obs, w, h)
        for r, ((u, v), lab) in enumerate(zip(p, obs.labels_or_zeros())):
            if matched is None:
                ax.plot(u, v, "x", color="red", ms=8, mew=2)
            else:
                hit = r in matched[k]
                ax.plot(u, v, "o", ms=7, mfc="C0" if hit else "none",
                        mec="C0" if hit else "0.5", mew=1.5)
            text = str(r) if labels == "index" else CLASS_NAMES.get(int(lab), "?")
            ax.text(u + 12, v - 12, text, fontsize=7 if labels == "index" else 6,
                    color="yellow" if img is not None and labels == "class" else "0.15")
        out.append((w, h, img is not None))
        pix.append(p)
    for i, j, colour, ls in lines:
        fig.add_artist(ConnectionPatch(xyA=tuple(pix[0][i]), xyB=tuple(pix[1][j]),
                                       coordsA="data", coordsB="data", axesA=axes[0],
                                       axesB=axes[1], color=colour, lw=1.4, ls=ls, alpha=0.9))
    return out


def camera_centres(pair: Pair):
    """Each vehicle's sensor in the world x-y plane as (centre [2], forward unit vector [2]),
    from its GNSS pose, else a rigid fit of its camera-frame positions onto its world positions;
    None where unknown."""
    from coid.data.perturb import procrustes

    out = []
    for o in (pair.a, pair.b):
        if o.gnss_pose is not None:
            rot, centre = np.asarray(o.gnss_pose)[:3, :3], np.asarray(o.gnss_pose)[:2, 3]
        elif o.pos_world is not None and len(o) >= 3:
            # CAD's cameras are level: fix the sign by the one the data has (det -1 on CAD)
            r_free, _ = procrustes(o.pos, o.pos_world)
            rot, t = procrustes(o.pos, o.pos_world, np.linalg.det(r_free))
            centre = t[:2]
        else:
            return None
        # the sensor's forward axis (camera z, lidar x) in the world plane
        forward = (np.asarray(rot) @ bev_basis(o.frame)[1])[:2]
        norm = np.linalg.norm(forward)
        out.append((np.asarray(centre, float), forward / norm if norm > 1e-9 else None))
    return out
