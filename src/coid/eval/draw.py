"""The one way a pair's two camera views are drawn, for ``coid view`` and the report's
qualitative figures: each view's rendered frame (or a blank canvas of the camera's size), its
objects at their pixel positions, and correspondence lines from one view to the other.
"""

from __future__ import annotations

import numpy as np

from coid.data.types import CLASS_NAMES, Pair

CANVAS = (1920, 1080)  # the CAD cameras' size, for data that stores no frame
RIGHT, WRONG, MISSED = "#1a9e1a", "#d62728", "#ff9f1c"


def pixels(obs, w: int, h: int) -> np.ndarray:
    """[n, 2] the stored pixel centres, or a 120° pinhole projection of the camera-frame
    positions where none are stored."""
    if obs.pix is not None:
        return obs.pix
    f = (w / 2) / np.tan(np.radians(60))
    z = np.maximum(obs.pos[:, 2], 0.1)
    return np.stack([w / 2 + f * obs.pos[:, 0] / z, h / 2 + f * obs.pos[:, 1] / z], 1)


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
    """Each vehicle's camera in the world x-y plane as (centre [2], forward unit vector [2]),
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
        forward = np.asarray(rot)[:2, 2]  # the camera's z axis (forward) in the world plane
        norm = np.linalg.norm(forward)
        out.append((np.asarray(centre, float), forward / norm if norm > 1e-9 else None))
    return out
