"""``coid demo``, the main job on the embedded default: generate a synthetic set, fit every
method's threshold on half of its runs, print the comparison table on the other half."""

from __future__ import annotations

from coid.data.npz import PairSet, from_pairs, save
from coid.data.types import DataError
from coid.eval.protocol import evaluate
from coid.eval.tables import markdown_table
from coid.matchers.registry import available_methods, get_matcher, unavailable_note
from coid.sim.synthetic import generate_pairs


def run_demo(n_pairs: int = 600, seed: int = 0, out: str | None = None) -> str:
    if n_pairs < 1:
        raise DataError(f"--pairs {n_pairs}: the demo needs pairs to compare methods on")
    arrays = from_pairs(generate_pairs(n_pairs, seed=seed))
    if out:
        save(out, arrays)
    data = PairSet(arrays, source=out or f"synthetic(seed={seed})")
    runs = data.runs()
    if len(runs) < 2:
        raise DataError(f"--pairs {n_pairs} makes {len(runs)} run: the demo fits thresholds on "
                        "half of the runs and reports on the other half, so it needs at least "
                        "2 runs: give more --pairs")
    half = max(1, len(runs) // 2)
    calib_spec, report_spec = ",".join(runs[:half]), ",".join(runs[half:])
    calib, report = data.select(calib_spec), data.select(report_spec)
    summaries = [evaluate(get_matcher(name), report, calib, n_boot=200).summary
                 for name in available_methods()]
    head = (f"synthetic street scenes: {len(data)} pairs in {len(runs)} runs (seed {seed}); "
            f"thresholds fit on runs {runs[0]}-{runs[half - 1]}, reported on runs "
            f"{runs[half]}-{runs[-1]} ({len(report)} pairs)\n")
    return head + "\n" + markdown_table(summaries) + absent_rows()


def absent_rows() -> str:
    """One line naming the rows left out here and the extra each needs, or nothing."""
    note = unavailable_note()
    return f"\n{note}" if note else ""


def add_parser(sub) -> None:
    p = sub.add_parser("demo", help="generate a small synthetic set and compare every method")
    p.add_argument("--pairs", type=int, default=600)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", help="also keep the generated data here (.npz)")
    p.set_defaults(func=run)


def run(args) -> int:
    print(run_demo(n_pairs=args.pairs, seed=args.seed, out=args.out))
    return 0
