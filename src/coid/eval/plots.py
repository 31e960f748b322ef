"""The report's figures, drawn with matplotlib (the ``plot`` extra) on the Agg backend.

Each function takes plain numbers (see ``coid.eval.studies``) and writes one PNG.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from coid.data.extras import install_hint
from coid.data.types import CLASS_NAMES, horizontal_fov
from coid.eval.draw import CANVAS, MISSED, RIGHT, WRONG, footprints, match_lines, two_views

DPI = 110
PAPER = "#555555"


def require_matplotlib():
    """matplotlib.pyplot on the Agg backend, or an ImportError that says how to get it."""
    try:
        import matplotlib
    except ImportError as e:
        raise ImportError(f"coid report needs the 'plot' extra (no module {e.name!r}): "
                          f"{install_hint('plot')}", name=e.name) from e
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _colours(names: list[str]) -> dict[str, tuple]:
    plt = require_matplotlib()
    cmap = plt.get_cmap("tab10")
    return {n: cmap(i % 10) for i, n in enumerate(names)}


def _save(fig, path: Path) -> Path:
    fig.savefig(path, dpi=DPI, bbox_inches="tight")
    require_matplotlib().close(fig)
    return path


def _grid(n: int, ncols: int = 4, w: float = 4.0, h: float = 3.2):
    plt = require_matplotlib()
    ncols = min(ncols, max(n, 1))
    nrows = int(np.ceil(n / ncols)) if n else 1
    fig, axes = plt.subplots(nrows, ncols, figsize=(w * ncols, h * nrows), squeeze=False)
    for ax in axes.ravel()[n:]:
        ax.set_visible(False)
    return fig, axes.ravel()


def pr_curves(curves: dict[str, dict], path: Path) -> Path:
    """``curves``: name -> {precision, recall, auc, auc_ci, op (recall, precision)}."""
    plt = require_matplotlib()
    col = _colours(list(curves))
    fig, ax = plt.subplots(figsize=(6.4, 5.2))
    for name, c in curves.items():
        ci = (f"[{c['auc_ci'][0]:.3f}, {c['auc_ci'][1]:.3f}]" if c["auc_ci"]
              else c.get("ci_note", "n/a"))
        ax.plot(c["recall"], c["precision"], color=col[name], lw=1.6,
                label=f"{name}  AUC {c['auc']:.3f} {ci}")
        ax.plot(*c["op"], "o", color=col[name], ms=5)
    ax.set_xlabel("recall (fraction of true correspondences)")
    ax.set_ylabel("precision (fraction of retrieved matches)")
    ax.set_xlim(0, 1.01)
    ax.set_ylim(0, 1.01)
    ax.grid(alpha=0.3)
    ax.set_title("Precision-recall, matches ranked by confidence\n"
                 "(dot: operating point; AUC with 95 % interval over runs)", fontsize=10)
    ax.legend(loc="lower left", fontsize=8, framealpha=0.9)
    return _save(fig, path)


def threshold_study(curves: dict[str, dict], path: Path, paper_theta: float = 0.13) -> Path:
    """``curves``: name -> {label, fitted, report: threshold_curve, calib: threshold_curve or
    None}; F1, P, R on the report data (F1 with its band) and F1 on the calibration data."""
    fig, axes = _grid(len(curves))
    for ax, (name, c) in zip(axes, curves.items()):
        r = c["report"]
        x = r["grid"]
        ax.fill_between(x, r["lo"][:, 2], r["hi"][:, 2], color="C0", alpha=0.2, lw=0)
        ax.plot(x, r["prf"][:, 2], color="C0", lw=1.8, label="F1 (report runs)")
        ax.plot(x, r["prf"][:, 0], color="C2", lw=1.1, label="precision")
        ax.plot(x, r["prf"][:, 1], color="C3", lw=1.1, label="recall")
        if c.get("calib") is not None:
            ax.plot(x, c["calib"]["prf"][:, 2], color="C0", ls="--", lw=1.1,
                    label="F1 (calibration runs)")
        ax.axvline(c["fitted"], color="k", lw=1.0, ls=":")
        ax.annotate(f"fitted {c['fitted']:.3g}", (c["fitted"], 0.03), xytext=(4, 0),
                    textcoords="offset points", fontsize=7)
        if c.get("theta_like"):
            ax.axvline(paper_theta, color=PAPER, lw=0.8, ls="-.")
            ax.annotate(f"paper {paper_theta}", (paper_theta, 0.93), xytext=(4, 0),
                        textcoords="offset points", fontsize=7, color=PAPER)
        ax.set_ylim(0, 1.02)
        ax.set_xlabel(c["label"])
        ax.set_ylabel("rate")
        ax.set_title(name, fontsize=10)
        ax.grid(alpha=0.3)
    fig.suptitle("Threshold study: F1 (band: 95 % over runs), precision and recall against each "
                 "method's threshold", fontsize=10)
    fig.tight_layout()
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="upper center", bbox_to_anchor=(0.5, 0.0), ncol=4,
               fontsize=8, frameon=False)
    return _save(fig, path)


def noise_study(sweeps: dict[str, dict], path: Path, xlabel: str, title: str,
                mark: tuple[float, str] | None = None, top_axis=None,
                reference: dict[str, float] | None = None) -> Path:
    """``sweeps``: name -> {levels, f1, lo, hi}; F1 against the noise level, 95 % bands;
    ``reference``: name -> F1 of the unmodified subset, drawn as a short tick on the right."""
    plt = require_matplotlib()
    col = _colours(list(sweeps))
    fig, ax = plt.subplots(figsize=(8.6, 4.8))
    for name, s in sweeps.items():
        x = np.asarray(s["levels"])
        if not s.get("flat"):  # a flat line's band is the one of the other study
            ax.fill_between(x, s["lo"], s["hi"], color=col[name], alpha=0.10, lw=0)
        style = "--" if s.get("flat") else "-"
        ax.plot(x, s["f1"], style, marker="o", ms=3.5, color=col[name], lw=1.5,
                label=name + (" (no GNSS input)" if s.get("flat") else ""))
        if reference and name in reference:
            ax.plot([x[-1] * 1.03], [reference[name]], "<", color=col[name], ms=6, clip_on=False)
    if reference:
        ax.plot([], [], "<", color="0.4", ms=6, label="the same pairs as recorded")
    if mark is not None:
        ax.axvline(mark[0], color=PAPER, lw=0.9, ls="-.")
        ax.annotate(mark[1], (mark[0], 0.02), xytext=(4, 0), textcoords="offset points",
                    fontsize=8, color=PAPER)
    ax.set_ylim(0, 1.02)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("F1 (pooled over pairs)")
    ax.grid(alpha=0.3)
    ax.set_title(title, fontsize=10, pad=30 if top_axis is not None else 6)
    ax.legend(fontsize=7.5, loc="upper left", bbox_to_anchor=(1.04, 1.0), frameon=False)
    if top_axis is not None:
        top = ax.secondary_xaxis("top", functions=top_axis[0])
        top.set_xlabel(top_axis[1], fontsize=8)
    fig.tight_layout()
    return _save(fig, path)


def reliability(diagrams: dict[str, dict], path: Path) -> Path:
    """``diagrams``: name -> studies.reliability(...)."""
    fig, axes = _grid(len(diagrams), w=3.6, h=3.4)
    for ax, (name, d) in zip(axes, diagrams.items()):
        edges = d["edges"]
        centres = (edges[:-1] + edges[1:]) / 2
        share = d["count"] / max(d["count"].sum(), 1)
        ax.bar(centres, share, width=np.diff(edges) * 0.9, color="0.85",
               label="share of matches")
        ax.plot([0, 1], [0, 1], color="0.4", lw=0.8, ls="--", label="perfect calibration")
        ok = d["count"] > 0
        x, y = d["confidence"][ok], d["precision"][ok]
        err = np.stack([y - d["lo"][ok], d["hi"][ok] - y])
        ax.errorbar(x, y, yerr=np.clip(err, 0, None), fmt="o-", ms=3.5, color="C0", lw=1.2,
                    capsize=2, label="observed precision")
        ax.set_xlim(0, 1)
        ax.set_ylim(0, 1.02)
        ax.set_xlabel("confidence of the match")
        ax.set_ylabel("precision / share")
        ax.set_title(f"{name}  (ECE {d['ece']:.3f})", fontsize=9)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=6.5, loc="upper left")
    fig.suptitle("Reliability: retrieved matches binned by confidence (bars: 95 % over runs)",
                 fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


FOV_DEG = 120.0  # CAD's cameras (and the simulator's default)


def qualitative(pair, outcome, method: str, path: Path, images=(None, None),
                centres=None, size=CANVAS) -> Path:
    """The two views one above the other (``draw.two_views``) and a bird's-eye plot of both
    vehicles' objects in the world frame beside them.

    Green: correct match; red: wrong match; orange dashed: a true correspondence the method
    missed; hollow grey: unmatched (non-covisible objects correctly left alone among them).
    """
    plt = require_matplotlib()

    fig = plt.figure(figsize=(15, 8.4))
    gs = fig.add_gridspec(2, 2, width_ratios=[1.55, 1], wspace=0.12, hspace=0.12)
    views = [fig.add_subplot(gs[0, 0]), fig.add_subplot(gs[1, 0])]
    bev = fig.add_subplot(gs[:, 1])
    truth = {(int(i), int(j)) for i, j in outcome.gt}
    pred = [(int(i), int(j)) for i, j in outcome.pred]
    lines = match_lines(pred, outcome.gt)
    missed = [(i, j) for i, j, _, ls in lines if ls == "--"]
    drawn = two_views(fig, views, pair, images, lines,
                      matched=({i for i, _ in pred}, {j for _, j in pred}), size=size)
    for ax, obs, side, (w, h, rendered) in zip(views, (pair.a, pair.b), "ab", drawn):
        classes = ", ".join(f"{n} {CLASS_NAMES.get(int(c), '?')}" for c, n in
                            zip(*np.unique(obs.labels_or_zeros(), return_counts=True)))
        where = "all round (a 360° panorama)" if obs.pix is None and obs.frame == "lidar" \
            else "at their pixel positions"
        ax.set_title(f"vehicle {side}: {len(obs)} objects ({classes}) {where}, "
                     f"{'rendered frame' if rendered else f'{w}x{h} canvas'}", fontsize=9)
    _bev(bev, pair, pred, truth, missed, centres)
    ok = sum((i, j) in truth for i, j in pred)
    fig.suptitle(f"{method} on pair {pair.pair_id} (run {pair.run}, frame {pair.frame}): "
                 f"{ok} correct (green), {len(pred) - ok} wrong (red), {len(missed)} missed "
                 f"(orange, dashed) of {len(truth)} true; hollow grey: unmatched", fontsize=10)
    return _save(fig, path)


def _bev(ax, pair, pred, truth, missed, centres):
    if pair.a.pos_world is None or pair.b.pos_world is None:
        a, b = pair.a.bev, pair.b.bev
        ax.set_title("bird's-eye, sensor frames (no world positions)", fontsize=9)
        unit = "sensor"
    else:
        a, b = pair.a.world_xy, pair.b.world_xy
        ax.set_title("bird's-eye, world frame (through each GNSS pose)", fontsize=9)
        unit = "world"
    for i, j in pred:
        ax.plot([a[i, 0], b[j, 0]], [a[i, 1], b[j, 1]], "-", lw=2.4, zorder=3,
                color=RIGHT if (i, j) in truth else WRONG)
    for i, j in missed:
        ax.plot([a[i, 0], b[j, 0]], [a[i, 1], b[j, 1]], "--", lw=2.0, zorder=3, color=MISSED)
    ax.plot(a[:, 0], a[:, 1], "o", ms=6, mfc="none", mec="C0", mew=1.4, label="vehicle a")
    ax.plot(b[:, 0], b[:, 1], "^", ms=6, mfc="none", mec="C1", mew=1.4, label="vehicle b")
    from matplotlib.patches import Polygon, Wedge

    for obs, colour in ((pair.a, "C0"), (pair.b, "C1")):
        corners = footprints(obs, world=unit == "world")
        for quad in () if corners is None else corners:  # each 3D box's footprint
            ax.add_patch(Polygon(quad, closed=True, fill=False, ec=colour, lw=0.9, alpha=0.8))
    if centres is not None and unit == "world":
        for (c, forward), obs, colour, name in zip(centres, (pair.a, pair.b), ("C0", "C1"),
                                                   ("a", "b")):
            ax.plot(c[0], c[1], "s", color=colour, ms=8)
            if forward is not None:  # heading and the field of view (a LiDAR's all round), 30 m
                heading = np.degrees(np.arctan2(forward[1], forward[0]))
                half = horizontal_fov(obs.frame, FOV_DEG) / 2
                ax.add_patch(Wedge(c, 30.0, heading - half, heading + half,
                                   color=colour, alpha=0.07, lw=0))
                ax.annotate("", c + 6 * forward, c, arrowprops={"arrowstyle": "->",
                                                                "color": colour, "lw": 1.4})
            ax.annotate(f"{obs.frame} {name}", (c[0], c[1]), xytext=(-8, -12), ha="right",
                        textcoords="offset points", fontsize=7, color=colour)
    # labels beside the markers (6-point markers), a's up-left and b's down-right
    for k, (x, y) in enumerate(a):
        ax.annotate(str(k), (x, y), xytext=(-6, 5), ha="right", textcoords="offset points",
                    fontsize=6.5, color="C0")
    for k, (x, y) in enumerate(b):
        ax.annotate(str(k), (x, y), xytext=(6, -5), ha="left", va="top",
                    textcoords="offset points", fontsize=6.5, color="C1")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel(f"{unit} x (m)" if unit == "world" else "sensor right (m)")
    ax.set_ylabel(f"{unit} y (m)" if unit == "world" else "sensor forward (m)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="best")


def pose_cdf(errors: dict[str, dict], path: Path, bounds=(1.0, 2.0, 3.0)) -> Path:
    """``errors``: name -> {"rte_m": [P], "rre_deg": [P]} (inf: no pose); the fraction of pairs
    within each error, one panel per error, the success bounds dotted."""
    plt = require_matplotlib()
    col = _colours(list(errors))
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for ax, key, unit, top in ((axes[0], "rte_m", "RTE (m)", 6.0),
                               (axes[1], "rre_deg", "RRE (deg)", 6.0)):
        for name, e in errors.items():
            x = np.sort(np.asarray(e[key], np.float64))
            if not len(x):
                continue
            frac = np.arange(1, len(x) + 1) / len(x)
            ax.step(np.minimum(x, top * 1.5), frac, where="post", color=col[name], lw=1.5,
                    label=name)
        for b in bounds:
            ax.axvline(b, color=PAPER, ls=":", lw=0.8)
        ax.set_xlim(0, top)
        ax.set_ylim(0, 1.01)
        ax.set_xlabel(unit)
        ax.set_ylabel("fraction of pairs within")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="lower right", fontsize=8, framealpha=0.9)
    fig.suptitle("Relative-pose error against the pose fit on the true correspondences "
                 "(a pair without a pose never arrives)", fontsize=10)
    return _save(fig, path)
