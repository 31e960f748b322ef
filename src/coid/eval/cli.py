"""Subcommands of the evaluation layer: ``coid evaluate``, ``table``, ``pose-errors``,
``errors``, ``report`` and ``view``. Each runs through the one engine,
``coid.eval.protocol.evaluate``."""

from __future__ import annotations

import argparse
import sys

from coid.data.argtypes import at_least
from coid.data.cli import add_data_args, open_data
from coid.data.executor import add_executor_args, on_executor
from coid.data.types import DataError
from coid.matchers.cli import add_method_args, matcher_from_args, method_help


def add_parser(sub) -> None:
    p = sub.add_parser("evaluate", help="precision, recall, F1, AUC of one method")
    add_data_args(p)
    p.add_argument("--method", required=True, help=method_help())
    add_method_args(p)
    p.add_argument("--batch-average", action="store_true",
                   help="also report P/R/F1 averaged over batches of 500 pairs (authors' code)")
    p.add_argument("--save-predictions", metavar="FILE", help="every pair's matches, JSON lines")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--joint", action="store_true", help="a multi-agent set: joint matching of "
                   "each scene's agents (coid.match_many) as the headline, not pairwise")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--pose-truth", choices=("fit", "clean"), default="fit",
                   help="what the pose figures and the spread's cover are measured against: "
                   "fit, the pose fit on the true pairs (default); clean, the one the sensors' "
                   "clean poses give (simulated data)")
    _add_protocol_arg(p)
    add_executor_args(p)
    p.set_defaults(func=on_executor(run_evaluate))

    p = sub.add_parser("table", help="one Markdown row per method")
    add_data_args(p)
    p.add_argument("--method", action="append",
                   help=method_help("repeatable, default: all installed; "))
    add_method_args(p)
    p.add_argument("--json", action="store_true", help="print a JSON list, one object per method")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    _add_protocol_arg(p)
    add_executor_args(p)
    p.set_defaults(func=on_executor(run_table))

    p = sub.add_parser("pose-errors", help="relative-pose errors (RRE, RTE, success, pairs off "
                       "by more than --tol m) broken down by run, class, range, covisible count "
                       "or encounter")
    add_data_args(p, calibration=False)
    p.add_argument("--method", required=True, help=method_help())
    add_method_args(p)
    p.add_argument("--tol", type=at_least(0.0, float), default=3.0, help="metres (default 3)")
    p.add_argument("--by", type=_by_list, default=("run",), metavar="KEY,...",
                   help="comma-separated, of run, class, range, covisible, encounter (default: "
                   "run); class and range group a's truly matched objects")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=run_pose_errors)

    p = sub.add_parser("errors", help="false positives and negatives broken down by class, "
                       "range, covisible count, encounter, pose (right or wrong), kind or run")
    add_data_args(p)
    p.add_argument("--method", required=True, help=method_help())
    add_method_args(p)
    p.add_argument("--by", type=_error_keys, default=("pose", "kind"), metavar="KEY,...",
                   help="comma-separated, of class, range, covisible, encounter, pose, kind, run "
                   "(default: pose,kind)")
    p.add_argument("--pose-tol", type=at_least(0.0, float), default=2.0,
                   help="a pose is right where every true partner lies within this many metres "
                   "of where the true-pair fit puts it (default 2)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=run_errors)

    _add_report_parser(sub)

    p = sub.add_parser("view", help="draw one pair's two views with its correspondences",
                       description="A pair's two views (the rendered frames where the data "
                       "has them) and a bird's-eye plot: the ground-truth correspondences, or "
                       "with --method a matcher's (green right, red wrong, orange dashed "
                       "missed; hollow: unmatched). Needs the plot extra (matplotlib).")
    p.add_argument("data", help="a pair file or shard directory")
    p.add_argument("--pair", type=int, required=True, help="pair id")
    p.add_argument("--out", default=None, help="PNG path (default: pair-<id>.png)")
    p.add_argument("--method", default=None,
                   help=method_help("draw this matcher's answer instead: "))
    p.add_argument("--threshold", type=float, default=None,
                   help="the method's gate/θ (default: its stored one)")
    p.set_defaults(func=run_view)


def _add_protocol_arg(p) -> None:
    p.add_argument("--protocol", choices=("coid", "authors"), default="coid",
                   help="authors: P and R per batch of 500 pairs averaged, F1 of the means, the "
                   "threshold swept on the report pairs themselves (the authors' code; not held "
                   "out); default coid: pooled, threshold fit on --calibrate-runs")


def _authors(args, refuse: bool = True) -> bool:
    """Whether --protocol authors is asked for; it refuses a calibration or a given threshold."""
    if args.protocol != "authors":
        return False
    given = [f for f, v in (("--calibrate-runs", getattr(args, "calibrate_runs", None)),
                            ("--calibrate", getattr(args, "calibrate", None)),
                            ("--threshold", getattr(args, "threshold", None))) if v is not None]
    if refuse and given:
        raise DataError(f"--protocol authors sweeps the threshold on the report pairs "
                        f"themselves; it takes no {' or '.join(given)}")
    return True


def _evaluate(args, name, data, calib, **kw):
    from coid.eval.protocol import evaluate, evaluate_authors

    show = not getattr(args, "no_progress", False)
    truth = getattr(args, "pose_truth", "fit")
    if truth == "clean" and not data.has("clean_pose"):
        raise DataError(f"{data.source}: --pose-truth clean needs the sensors' clean poses "
                        "('clean_pose', which coid simulate writes); this data has none")
    if _authors(args):  # refused before any network loads
        return evaluate_authors(matcher_from_args(name, args), data, show=show, pose_truth=truth)
    return evaluate(matcher_from_args(name, args), data, calib, args.threshold, show=show,
                    pose_truth=truth, **kw)


def run_evaluate(args) -> int:
    from coid.eval.predictions import save_predictions
    from coid.eval.tables import describe, to_json, warn_intervals

    data, calib = open_data(args)
    if data.multi_agent or args.joint:
        from coid.eval.joint import print_joint

        return print_joint(args, matcher_from_args(args.method, args), data, calib)
    ev = _evaluate(args, args.method, data, calib, batch_average=args.batch_average)
    if args.save_predictions:
        save_predictions(args.save_predictions, ev.outcomes, ev.summary["method"],
                         ev.summary["threshold"])
    warn_intervals(ev.summary)
    print(to_json(ev.summary) if args.json else describe(ev.summary))
    return 0


def run_table(args) -> int:
    from coid.data.jsonio import dumps
    from coid.eval.tables import JSON_KEYS, markdown_table, warn_intervals
    from coid.matchers.registry import available_methods, unavailable_note

    data, calib = open_data(args)
    names = args.method or available_methods()
    if not args.method and unavailable_note():
        print(f"coid: note: {unavailable_note()}", file=sys.stderr)
    summaries = [_evaluate(args, n, data, calib).summary for n in names]
    warn_intervals(summaries[0])
    if args.json:
        print(dumps([{k: s[k] for k in JSON_KEYS if k in s} for s in summaries]))
    else:
        print(f"data: {data.source}, runs {summaries[0]['runs']}; threshold: "
              f"{summaries[0]['threshold_source']}\n")
        print(markdown_table(summaries))
    return 0


def _by_list(text: str) -> tuple[str, ...]:
    from coid.eval.pose import BY

    keys = tuple(k.strip() for k in text.split(",") if k.strip())
    bad = [k for k in keys if k not in BY]
    if bad or not keys:
        raise argparse.ArgumentTypeError(f"expected some of {','.join(BY)}, got {text!r}")
    return keys


def run_pose_errors(args) -> int:
    from coid.data.jsonio import dumps
    from coid.data.npz import load
    from coid.eval.pose import breakdown
    from coid.eval.protocol import evaluate

    ev = evaluate(matcher_from_args(args.method, args), load(args.data).select(args.runs),
                  threshold=args.threshold, n_boot=0, show=False)
    if "pose" not in ev.summary:
        raise DataError(f"method '{args.method}' estimates no relative pose; pose-errors takes "
                        "a method that returns relative_pose (coid methods)")
    tables = {by: breakdown(ev.outcomes, by, args.tol) for by in args.by}
    if not tables[args.by[0]]:
        raise DataError(f"{args.data}: no pair has a defined true pose (it needs object ids "
                        "and at least two true correspondences)")
    if args.json:
        print(dumps({"method": ev.summary["method"], "pose": ev.summary["pose"], "tol_m": args.tol,
                     "by": tables}))
        return 0
    for by, rows in tables.items():
        print(f"by {by}")
        for key, row in sorted(rows.items(), key=lambda kv: (kv[0] == "all", kv[0])):
            n = f"{row['objects']} objects of {row['pairs']} pairs" if "objects" in row \
                else f"{row['pairs']} pairs"
            ok = ", ".join(f"{v:.1%} {k}" for k, v in row["success"].items())
            print(f"{key}\t{row['wrong']} of {n} off by >= {args.tol} m\tRRE median "
                  f"{row['rre_deg_median']:.2f} deg, RTE median {row['rte_m_median']:.2f} m\t"
                  f"success {ok}\t(true pose, medians: |yaw| {row['true_yaw_deg']:.0f} deg, "
                  f"distance {row['true_distance_m']:.1f} m)")
    return 0


def _error_keys(text: str) -> tuple[str, ...]:
    from coid.eval.errors import BY

    keys = tuple(k.strip() for k in text.split(",") if k.strip())
    if not keys or any(k not in BY for k in keys):
        raise argparse.ArgumentTypeError(f"expected some of {','.join(BY)}, got {text!r}")
    return keys


def run_errors(args) -> int:
    from coid.data.jsonio import dumps
    from coid.eval.errors import breakdown, describe
    from coid.eval.protocol import evaluate

    data, calib = open_data(args)
    ev = evaluate(matcher_from_args(args.method, args), data, calib, args.threshold, n_boot=0,
                  show=False)
    tables = {by: breakdown(ev.outcomes, by, args.pose_tol) for by in args.by}
    if args.json:
        print(dumps({"method": ev.summary["method"], "f1": ev.summary["f1"],
                     "threshold": ev.summary["threshold"], "pose_tol_m": args.pose_tol,
                     "by": tables}))
        return 0
    print(f"{ev.summary['method']}: F1 {ev.summary['f1']:.4f} at threshold "
          f"{ev.summary['threshold']:.3g}")
    print("\n".join(describe(tables, args.pose_tol)))
    return 0


def _levels(text: str) -> tuple[float, ...]:
    try:
        vals = tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated metres, got {text!r}") from None
    if any(v < 0 for v in vals):
        raise argparse.ArgumentTypeError(f"noise levels must be >= 0, got {text!r}")
    return vals


def _add_report_parser(sub) -> None:
    p = sub.add_parser("report", help="the paper's experiments as one Markdown and HTML report",
                       description="Table II, PR curves, depth- and GNSS-noise studies, threshold "
                       "study, qualitative figures, runtime and reliability diagrams, written to "
                       "OUT/report.md and OUT/report.html (needs the plot extra: matplotlib).")
    add_data_args(p)
    p.add_argument("--method", action="append",
                   help=method_help("repeatable, default: every available method; "))
    p.add_argument("--out", required=True, help="directory to write the report into")
    p.add_argument("--seed", type=int, default=0, help="noise draws and the qualitative pairs")
    p.add_argument("--depth-levels", type=_levels, metavar="M,M,...",
                   help="depth noise σ along the camera rays, metres (default: 0,0.1,0.25,0.5,"
                   "0.75,1)")
    p.add_argument("--gnss-levels", type=_levels, metavar="M,M,...",
                   help="GNSS noise σ per vehicle and axis, metres (default: 0,0.6,1.2,1.8,2.4,3)")
    p.add_argument("--yaw-per-m", type=at_least(0.0, float), default=0.2 / 1.2, metavar="DEG",
                   help="yaw noise σ per metre of GNSS σ, degrees (default: the paper's 0.2 deg "
                   "at 1.2 m)")
    p.add_argument("--sweep-method", action="append", metavar="NAME",
                   help="run the noise studies for these methods only (repeatable; default: all; "
                   "leave slow networks out here on a small machine)")
    p.add_argument("--sweep-max-pairs", type=at_least(0), default=400, metavar="N",
                   help="pairs of the report data the noise studies use, evenly spaced "
                   "(default: %(default)s; 0: all)")
    p.add_argument("--qualitative", type=at_least(0), default=3, metavar="N",
                   help="pairs to draw (default: %(default)s)")
    p.add_argument("--qualitative-method", action="append", metavar="NAME",
                   help="methods to draw them for (default: the best F1, and dmgm)")
    p.add_argument("--n-boot", type=at_least(1), default=1000, help="bootstrap draws over runs")
    p.add_argument("--threads", type=at_least(0), default=1,
                   help="torch CPU threads (default: 1; 0: torch's default)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--protocol", choices=("coid", "authors"), default="coid",
                   help="authors: Table II gains a column, F1 by the authors' protocol (batch "
                   "averages, θ swept on the report pairs); every other figure stays coid's")
    add_executor_args(p)
    p.set_defaults(func=on_executor(run_report))


def run_report(args) -> int:
    try:
        from coid.eval.plots import require_matplotlib

        require_matplotlib()
    except ImportError as e:
        raise DataError(str(e)) from None
    from coid.eval.report import ReportOptions, build_report

    data, calib = open_data(args)
    levels = {k: v for k, v in (("depth_levels", args.depth_levels),
                                ("gnss_levels", args.gnss_levels)) if v is not None}
    opts = ReportOptions(methods=args.method, seed=args.seed, yaw_deg_per_m=args.yaw_per_m,
                         sweep_methods=args.sweep_method, sweep_max_pairs=args.sweep_max_pairs,
                         qualitative=args.qualitative, qualitative_methods=args.qualitative_method,
                         n_boot=args.n_boot, threads=args.threads, show=not args.no_progress,
                         authors_protocol=_authors(args, refuse=False), **levels)
    path = build_report(data, calib, args.out, opts)
    print(f"wrote {path} and {path.with_suffix('.html')}")
    return 0


def run_view(args) -> int:
    from coid.eval.view import draw_pair

    out = args.out or f"pair-{args.pair}.png"
    draw_pair(args.data, args.pair, out, method=args.method, threshold=args.threshold)
    print(out)
    return 0
