"""Subcommands of the data layer (``coid info``, ``coid import-dmgm``, ``coid import-opencood``,
``coid import-v2x-seq``) and the data arguments every subcommand shares."""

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
    add_v2x_parsers(sub)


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


def _noise(text: str) -> tuple[float, float]:
    """``XY,YAW``: metres per axis, degrees; both >= 0."""
    import argparse
    import math

    try:
        xy, yaw = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected XY,YAW (metres, degrees), got {text!r}") \
            from None
    if not (xy >= 0 and yaw >= 0) or not math.isfinite(xy + yaw):
        raise argparse.ArgumentTypeError(f"XY and YAW must be finite and >= 0, got {text}")
    return xy, yaw


def add_v2x_parsers(sub) -> None:
    from coid.data.argtypes import at_least

    p = sub.add_parser("import-opencood", help="convert OPV2V, V2XSet or V2V4Real folders "
                       "(the OpenCOOD layout) into a pair file with ground truth")
    p.add_argument("src", help="a dataset, split or scenario folder (<scenario>/<cav_id>/"
                   "<timestamp>.yaml)")
    p.add_argument("dst", help="the .npz file to write")
    p.add_argument("--gnss-noise", type=_noise, default=(0.0, 0.0), metavar="XY,YAW",
                   help="pose error where a frame has no predicted_ego_pos: metres per axis, "
                   "degrees of yaw (default 0,0)")
    p.add_argument("--min-points", type=at_least(1), default=None, metavar="K",
                   help="keep a box only where the CAV's .pcd has K points inside it ('v2x' "
                   "extra)")
    p.add_argument("--seed", type=int, default=0, help="of the --gnss-noise draws")
    p.set_defaults(func=run_import_v2x, reader="opencood")

    p = sub.add_parser("import-v2x-seq", help="convert a V2X-Seq-SPD folder (vehicle and "
                       "infrastructure) into a pair file with ground truth")
    p.add_argument("src", help="the folder holding cooperative/, vehicle-side/ and "
                   "infrastructure-side/")
    p.add_argument("dst", help="the .npz file to write")
    p.add_argument("--gnss-noise", type=_noise, default=(0.0, 0.0), metavar="XY,YAW",
                   help="pose error added to both sides: metres per axis, degrees of yaw")
    p.add_argument("--seed", type=int, default=0, help="of the --gnss-noise draws")
    p.set_defaults(func=run_import_v2x, reader="v2x-seq")


def run_import_v2x(args) -> int:
    from coid.data.npz import save
    from coid.data.progress import progress

    bar = lambda items: progress(items, len(items), "import")  # noqa: E731
    if args.reader == "opencood":
        from coid.data.opencood import import_opencood

        arrays = import_opencood(args.src, args.gnss_noise, args.min_points, args.seed, bar)
    else:
        from coid.data.v2x_seq import import_v2x_seq

        arrays = import_v2x_seq(args.src, args.gnss_noise, args.seed, bar)
    save(args.dst, arrays)
    print(f"wrote {args.dst}: {len(arrays['pair_id'])} pairs, {len(arrays['pos'])} objects, "
          f"{len(set(arrays['pair_run'].tolist()))} runs")
    return 0
