"""The ``coid`` command line: thin wiring of the library's functions.

Every data problem is one line on standard error naming the file and the problem, exit status 2.
Progress bars go to standard error so that ``--json`` output stays clean.
"""

from __future__ import annotations

import argparse
import json
import sys

from coid.data.types import DataError


def _add_data_args(p, calibration: bool = True):
    p.add_argument("data", help="a pair file (.npz) or a directory of shards with manifest.json")
    p.add_argument("--runs", help="run ids to use, e.g. 084-087 or 069,071-073")
    if calibration:
        p.add_argument("--calibrate-runs", help="runs to fit the threshold on (of DATA, or of "
                       "--calibrate FILE where given); must not overlap --runs")
        p.add_argument("--calibrate", metavar="FILE", help="a separate calibration pair file")


def _option(text: str):
    key, sep, value = text.partition("=")
    if not sep:
        raise argparse.ArgumentTypeError(f"expected key=value, got {text!r}")
    try:
        return key, json.loads(value)
    except ValueError:
        return key, value


def _add_method_args(p):
    p.add_argument("--threshold", type=float, help="use this gate/θ instead of fitting one")
    p.add_argument("--checkpoint", help="weights for a learned method (default: the shipped ones)")
    p.add_argument("--assignment", choices=("clipped", "filter-after"),
                   help="learning-free matchers: gate inside the Hungarian (default) or after")
    p.add_argument("--option", type=_option, action="append", default=[], metavar="KEY=VALUE",
                   help="a method option, e.g. rotate=true (repeatable)")


def _open(args):
    from coid.data.npz import load

    data = load(args.data).select(args.runs)
    calib = None
    if getattr(args, "calibrate", None):
        calib = load(args.calibrate).select(args.calibrate_runs)
    elif getattr(args, "calibrate_runs", None):
        calib = load(args.data).select(args.calibrate_runs)
    return data, calib


def _matcher(name: str, args):
    from coid.match import get_matcher

    kwargs = dict(args.option)
    if args.assignment:
        kwargs["assignment"] = args.assignment
    if args.checkpoint:
        kwargs["checkpoint"] = args.checkpoint
    try:
        return get_matcher(name, **kwargs)
    except KeyError as e:
        raise DataError(str(e.args[0])) from None


def cmd_info(args):
    from coid.data.npz import load
    from coid.data.stats import describe, render

    info = describe(load(args.data).select(args.runs))
    print(json.dumps(info) if args.json else render(info))


def cmd_evaluate(args):
    from coid.eval.predictions import save_predictions
    from coid.eval.protocol import evaluate
    from coid.eval.tables import describe, to_json

    data, calib = _open(args)
    summary, outcomes = evaluate(_matcher(args.method, args), data, calib, args.threshold,
                                 batch_average=args.batch_average)
    if args.save_predictions:
        save_predictions(args.save_predictions, outcomes)
    print(to_json(summary) if args.json else describe(summary))


def cmd_table(args):
    from coid.eval.protocol import evaluate
    from coid.eval.tables import JSON_KEYS, markdown_table
    from coid.match.registry import available_methods

    data, calib = _open(args)
    names = args.method or available_methods()
    summaries = [evaluate(_matcher(n, args), data, calib, args.threshold)[0] for n in names]
    if args.json:
        print(json.dumps([{k: s[k] for k in JSON_KEYS if k in s} for s in summaries]))
    else:
        print(f"data: {data.source}, runs {summaries[0]['runs']}; threshold: "
              f"{summaries[0]['threshold_source']}\n")
        print(markdown_table(summaries))


def _levels(text: str) -> tuple[float, ...]:
    try:
        vals = tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated metres, got {text!r}") from None
    if any(v < 0 for v in vals):
        raise argparse.ArgumentTypeError(f"noise levels must be >= 0, got {text!r}")
    return vals


def cmd_pose_errors(args):
    from coid.data.npz import load
    from coid.eval.pose import pose_errors

    counts = pose_errors(_matcher(args.method, args), load(args.data).select(args.runs).pairs(),
                         args.tol)
    if args.json:
        print(json.dumps(counts))
        return
    for run, row in sorted(counts.items(), key=lambda kv: (kv[0] == "all", kv[0])):
        print(f"{run}\t{row['wrong']} of {row['pairs']} pairs with the pose off by >= {args.tol} m"
              f"\t(true pose, medians: |yaw| {row['true_yaw_deg']:.0f} deg, "
              f"distance {row['true_distance_m']:.1f} m)")


def cmd_report(args):
    try:
        from coid.eval.plots import require_matplotlib

        require_matplotlib()
    except ImportError as e:
        raise DataError(str(e)) from None
    from coid.eval.report import ReportOptions, build_report

    data, calib = _open(args)
    levels = {k: v for k, v in (("depth_levels", args.depth_levels),
                                ("gnss_levels", args.gnss_levels)) if v is not None}
    opts = ReportOptions(methods=args.method, seed=args.seed, yaw_deg_per_m=args.yaw_per_m,
                         sweep_methods=args.sweep_method, sweep_max_pairs=args.sweep_max_pairs,
                         qualitative=args.qualitative, qualitative_methods=args.qualitative_method,
                         n_boot=args.n_boot, threads=args.threads, show=not args.no_progress,
                         **levels)
    path = build_report(data, calib, args.out, opts)
    print(f"wrote {path} and {path.with_suffix('.html')}")


def cmd_import_dmgm(args):
    from coid.data.dmgm_format import import_dmgm
    from coid.data.npz import save
    from coid.eval.protocol import progress

    arrays = import_dmgm(args.src, progress=lambda ids: progress(ids, len(ids), "import"))
    save(args.dst, arrays)
    print(f"wrote {args.dst}: {len(arrays['pair_id'])} pairs, {len(arrays['pos'])} objects")


def cmd_fit_coid(args):
    from coid.data.npz import load
    from coid.train.coid_fit import fit

    drop = tuple(args.drop_feature or ())
    print(json.dumps(fit(load(args.data).select(args.runs), args.out, seed=args.seed, drop=drop),
                     indent=1))


def cmd_demo(args):
    from coid.eval.demo import run_demo

    print(run_demo(n_pairs=args.pairs, seed=args.seed, out=args.out))


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="coid", description="Correspondence identification "
                                 "between two connected vehicles' observations.")
    sub = ap.add_subparsers(dest="command", required=True)

    p = sub.add_parser("info", help="pairs, runs, objects per graph, covisible per pair, classes")
    _add_data_args(p, calibration=False)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_info)

    p = sub.add_parser("evaluate", help="precision, recall, F1, AUC of one method")
    _add_data_args(p)
    p.add_argument("--method", required=True)
    _add_method_args(p)
    p.add_argument("--batch-average", action="store_true",
                   help="also report P/R/F1 averaged over batches of 500 pairs (authors' code)")
    p.add_argument("--save-predictions", metavar="FILE", help="every pair's matches, JSON lines")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_evaluate)

    p = sub.add_parser("table", help="one Markdown row per method")
    _add_data_args(p)
    p.add_argument("--method", action="append", help="methods to include (default: all)")
    _add_method_args(p)
    p.add_argument("--json", action="store_true", help="print a JSON list, one object per method")
    p.set_defaults(func=cmd_table)

    p = sub.add_parser("pose-errors", help="pairs whose estimated relative pose is off by more "
                       "than --tol metres from the ground-truth pose, per run")
    _add_data_args(p, calibration=False)
    p.add_argument("--method", required=True)
    _add_method_args(p)
    p.add_argument("--tol", type=float, default=3.0, help="metres (default 3)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_pose_errors)

    p = sub.add_parser("report", help="the paper's experiments as one Markdown and HTML report",
                       description="Table II, PR curves, depth- and GNSS-noise studies, threshold "
                       "study, qualitative figures, runtime and reliability diagrams, written to "
                       "OUT/report.md and OUT/report.html (needs the plot extra: matplotlib).")
    _add_data_args(p)
    p.add_argument("--method", action="append", help="methods to include (repeatable; default: "
                   "every available method)")
    p.add_argument("--out", required=True, help="directory to write the report into")
    p.add_argument("--seed", type=int, default=0, help="noise draws and the qualitative pairs")
    p.add_argument("--depth-levels", type=_levels, metavar="M,M,...",
                   help="depth noise σ along the camera rays, metres (default: 0,0.1,0.25,0.5,"
                   "0.75,1)")
    p.add_argument("--gnss-levels", type=_levels, metavar="M,M,...",
                   help="GNSS noise σ per vehicle and axis, metres (default: 0,0.6,1.2,1.8,2.4,3)")
    p.add_argument("--yaw-per-m", type=float, default=0.2 / 1.2, metavar="DEG",
                   help="yaw noise σ per metre of GNSS σ, degrees (default: the paper's 0.2 deg "
                   "at 1.2 m)")
    p.add_argument("--sweep-method", action="append", metavar="NAME",
                   help="run the noise studies for these methods only (repeatable; default: all; "
                   "leave slow networks out here on a small machine)")
    p.add_argument("--sweep-max-pairs", type=int, default=400, metavar="N",
                   help="pairs of the report data the noise studies use, evenly spaced "
                   "(default: %(default)s; 0: all)")
    p.add_argument("--qualitative", type=int, default=3, metavar="N",
                   help="pairs to draw (default: %(default)s)")
    p.add_argument("--qualitative-method", action="append", metavar="NAME",
                   help="methods to draw them for (default: the best F1, and dmgm)")
    p.add_argument("--n-boot", type=int, default=1000, help="bootstrap draws over runs")
    p.add_argument("--threads", type=int, default=1, help="torch CPU threads (default: 1)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_report)

    p = sub.add_parser("import-dmgm", help="convert the authors' proc_s/proc_t folders")
    p.add_argument("src", help="folder holding proc_s/ and proc_t/")
    p.add_argument("dst", help="the .npz file to write")
    p.set_defaults(func=cmd_import_dmgm)

    p = sub.add_parser("fit-coid", help="fit the coid matcher's learned parts on training runs")
    p.add_argument("data")
    p.add_argument("--runs", help="training runs, e.g. 069-083")
    p.add_argument("--out", required=True, help="the weights file to write (.npz)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--drop-feature", action="append", metavar="NAME",
                   help="an ablation: the MLPs ignore this candidate feature (repeatable; names "
                   "in coid.models.pair_scorer.FEATURES, e.g. s_app, hog_cos)")
    p.set_defaults(func=cmd_fit_coid)

    from coid.sim.cli import add_simulate_parser, add_view_parser

    add_simulate_parser(sub)
    add_view_parser(sub)

    p = sub.add_parser("demo", help="generate a small synthetic set and compare every method")
    p.add_argument("--pairs", type=int, default=600)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", help="also keep the generated data here (.npz)")
    p.set_defaults(func=cmd_demo)

    # train, bench and match keep their logic in the library; each imports only when chosen
    from coid import api, bench
    from coid.train import cli as train_cli

    train_cli.add_parser(sub)
    bench.add_parser(sub)
    api.add_parser(sub)
    return ap


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        code = args.func(args)
    except DataError as e:
        print(f"coid: error: {e}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        return 0
    except KeyboardInterrupt:
        return 130
    return int(code or 0)


if __name__ == "__main__":
    sys.exit(main())
