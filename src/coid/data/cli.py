"""Subcommands of the data layer (``coid info``, ``coid import-dmgm``) and the data arguments
every subcommand shares."""

from __future__ import annotations

import argparse

from coid.data.jsonio import dumps


def add_data_args(p: argparse.ArgumentParser, calibration: bool = True) -> None:
    p.add_argument("data", help="a pair file (.npz) or a directory of shards with manifest.json")
    p.add_argument("--runs", help="run ids to use, e.g. 084-087 or 069,071-073")
    if calibration:
        p.add_argument("--calibrate-runs", help="runs to fit the threshold on (of DATA, or of "
                       "--calibrate FILE where given); must not overlap --runs")
        p.add_argument("--calibrate", metavar="FILE", help="a separate calibration pair file")


def open_data(args):
    """(report data, calibration data or None) as ``add_data_args``' arguments name them."""
    from coid.data.npz import load

    data = load(args.data).select(args.runs)
    calib = None
    if getattr(args, "calibrate", None):
        calib = load(args.calibrate).select(args.calibrate_runs)
    elif getattr(args, "calibrate_runs", None):
        calib = load(args.data).select(args.calibrate_runs)
    return data, calib


def add_parser(sub) -> None:
    p = sub.add_parser("info", help="pairs, runs, objects per graph, covisible per pair, classes")
    add_data_args(p, calibration=False)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=run_info)

    p = sub.add_parser("import-dmgm", help="convert the authors' proc_s/proc_t folders")
    p.add_argument("src", help="folder holding proc_s/ and proc_t/")
    p.add_argument("dst", help="the .npz file to write")
    p.set_defaults(func=run_import_dmgm)


def run_info(args) -> int:
    from coid.data.npz import load
    from coid.data.stats import describe, render

    info = describe(load(args.data).select(args.runs))
    print(dumps(info) if args.json else render(info))
    return 0


def run_import_dmgm(args) -> int:
    from coid.data.dmgm_format import import_dmgm
    from coid.data.npz import save
    from coid.data.progress import progress

    arrays = import_dmgm(args.src, progress=lambda ids: progress(ids, len(ids), "import"))
    save(args.dst, arrays)
    print(f"wrote {args.dst}: {len(arrays['pair_id'])} pairs, {len(arrays['pos'])} objects")
    return 0
