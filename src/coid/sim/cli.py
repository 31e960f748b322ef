"""``coid simulate``: its parser and command, for coid.cli to wire in.

Cluster use: every shard (one run) depends only on the seed and its index, so a job array runs
one shard per task, and one final call with the same settings writes the manifests::

    # SLURM: #SBATCH --array=0-694   (ceil(69469 / 100) shards)
    coid simulate --pairs 69469 --out /data/cad-sim --seed 0 --only-shards $SLURM_ARRAY_TASK_ID
    # then, once all tasks are done (it generates nothing but what is missing):
    coid simulate --pairs 69469 --out /data/cad-sim --seed 0

On a Ray cluster one call does both: ``--executor ray --address auto`` (docs/scale.md).
"""

from __future__ import annotations

import sys

from coid.data import executor
from coid.data.executor import add_executor_args
from coid.data.jsonio import dumps
from coid.data.runs import parse_runs


def add_parser(subparsers):
    from coid.data.argtypes import at_least
    from coid.sim.scenes import SCENARIOS

    p = subparsers.add_parser(
        "simulate", help="generate a CAD-like pair set with SUMO traffic and Open3D rendering",
        description="Generate pairs of connected-vehicle observations at street intersections "
        "(needs the 'sim' extra). Resumable: run the same command again after a kill.")
    p.add_argument("--scenarios", default=",".join(SCENARIOS),
                   help=f"comma-separated, of: {', '.join(SCENARIOS)} (default: all)")
    p.add_argument("--pairs", type=at_least(1), default=1000, help="pairs in all (default 1000)")
    p.add_argument("--out", required=True, help="output directory (shards, manifests, config)")
    p.add_argument("--workers", type=at_least(1), default=1, help="worker processes (default 1; "
                   "with --executor ray and no --address: the local Ray's CPUs, default all)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--save-images", action="store_true",
                   help="also write both rendered frames of every pair as PNG (slow: every ray)")
    p.add_argument("--pairs-per-run", type=at_least(1), default=100,
                   help="pairs per episode; one episode is one run and one shard (default 100)")
    p.add_argument("--width", type=at_least(16), default=1920)
    p.add_argument("--height", type=at_least(16), default=1080)
    p.add_argument("--fov", type=at_least(1.0, float, below=180.0), default=120.0,
                   help="horizontal field of view, degrees")
    p.add_argument("--depth-noise", type=at_least(0.0, float), default=0.0,
                   help="m, standard deviation")
    p.add_argument("--gnss-xy", type=at_least(0.0, float), default=1.2,
                   help="m, standard deviation per axis")
    p.add_argument("--gnss-yaw", type=at_least(0.0, float), default=0.2,
                   help="degrees, standard deviation")
    p.add_argument("--box-yaw-noise", type=at_least(0.0, float), default=5.0, metavar="DEG",
                   help="3D boxes: yaw error, degrees, standard deviation (default 5)")
    p.add_argument("--box-size-noise", type=at_least(0.0, float), default=0.1,
                   metavar="FRACTION", help="3D boxes: each size times exp(normal(0, FRACTION)) "
                   "(default 0.1)")
    p.add_argument("--min-objects", type=at_least(0), default=5, help="objects per view, at least")
    p.add_argument("--min-covisible", type=at_least(0), default=3,
                   help="covisible per pair, at least")
    p.add_argument("--same-arm-share", type=float, default=0.3,
                   help="share of encounters with both CAVs on one arm, abreast or in a file "
                   "(default 0.3)")
    p.add_argument("--opposite-share", type=float, default=0.2,
                   help="share of encounters from opposite arms; the rest come from crossing "
                   "arms (default 0.2)")
    p.add_argument("--agents", type=at_least(2), default=2,
                   help="connected vehicles per scene, 2 to 5, all at one intersection (default "
                   "2); above 2, --pairs and --pairs-per-run count scenes, each kept when every "
                   "view holds --min-objects and shares --min-covisible with another view")
    p.add_argument("--only-shards", default=None,
                   help="generate only these shard indices, e.g. 7 or 0-9,12 (a cluster job)")
    p.add_argument("--format", choices=("coid", "opencood"), default="coid",
                   help="opencood: also write each run as an OpenCOOD scenario, OUT/opencood/"
                   "<run>/<cav_id>/<timestamp>.yaml, for coid import-opencood (default coid)")
    p.add_argument("--no-progress", action="store_true")
    add_executor_args(p)
    p.set_defaults(func=run_simulate)
    return p


def _indices(spec: str | None) -> set[int] | None:
    if spec is None:
        return None
    out = set()
    for a, b in parse_runs(spec):
        out.update(range(int(a), int(b) + 1))
    return out


def config_from_args(args):
    from coid.sim.generate import SimConfig

    sensor = {"width": args.width, "height": args.height, "hfov_deg": args.fov,
              "depth_noise": args.depth_noise, "gnss_xy": args.gnss_xy,
              "gnss_yaw_deg": args.gnss_yaw, "box_yaw_noise_deg": args.box_yaw_noise,
              "box_size_noise": args.box_size_noise}
    defaults = {"width": 1920, "height": 1080, "hfov_deg": 120.0, "depth_noise": 0.0,
                "gnss_xy": 1.2, "gnss_yaw_deg": 0.2, "box_yaw_noise_deg": 5.0,
                "box_size_noise": 0.1}
    sensor = {k: v for k, v in sensor.items() if v != defaults[k]}  # config.json lists changes
    from coid.sim.traffic import Demand

    demand = {k: v for k, v in (("same_share", args.same_arm_share),
                                ("opposite_share", args.opposite_share))
              if v != getattr(Demand, k)}
    return SimConfig(scenarios=[s for s in args.scenarios.split(",") if s], pairs=args.pairs,
                     pairs_per_run=args.pairs_per_run, seed=args.seed,
                     min_objects=args.min_objects, min_covisible=args.min_covisible,
                     save_images=args.save_images, sensor=sensor, demand=demand,
                     format=args.format, agents=args.agents)


def run_simulate(args) -> int:
    from coid.sim.generate import generate
    from coid.sim.scenes import SCENARIOS

    bad = [s for s in args.scenarios.split(",") if s and s not in SCENARIOS]
    if bad:
        print(f"coid simulate: unknown scenario(s) {', '.join(bad)}; known: "
              f"{', '.join(SCENARIOS)}", file=sys.stderr)
        return 2
    if args.agents > 5 or (args.agents > 2 and args.save_images):
        print("coid simulate: --agents takes 2 to 5, and above 2 no --save-images",
              file=sys.stderr)
        return 2
    shares = (args.same_arm_share, args.opposite_share)
    if min(shares) < 0 or sum(shares) > 1:
        print("coid simulate: --same-arm-share and --opposite-share must be >= 0 and sum to at "
              "most 1", file=sys.stderr)
        return 2
    with executor.use(args.executor, args.address, num_cpus=args.workers
                      if args.workers > 1 else None):
        res = generate(config_from_args(args), args.out, workers=args.workers,
                       only=_indices(args.only_shards), progress=not args.no_progress,
                       executor=args.executor)
    res.pop("shards")
    print(dumps(res, indent=1))
    return 0
