"""``coid demo``, the main job on the embedded default: generate a synthetic set, fit every
method's threshold on half of its runs, print the comparison table on the other half."""

from __future__ import annotations

from coid.data.npz import PairSet, from_pairs, save
from coid.eval.protocol import evaluate
from coid.eval.tables import markdown_table
from coid.matchers.registry import METHODS, available_methods, get_matcher, missing
from coid.sim.synthetic import generate_pairs


def run_demo(n_pairs: int = 600, seed: int = 0, out: str | None = None) -> str:
    arrays = from_pairs(generate_pairs(n_pairs, seed=seed))
    if out:
        save(out, arrays)
    data = PairSet(arrays, source=out or f"synthetic(seed={seed})")
    runs = data.runs()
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
    """A line per optional extra whose methods are not installed here, naming their rows."""
    by_extra: dict[str, list[str]] = {}
    for name, m in METHODS.items():
        if m.extra and missing(name):
            by_extra.setdefault(m.extra, []).append(name)
    return "".join(f"\nnot shown: {', '.join(names)} (they need the '{extra}' extra: "
                   f"pip install 'coid[{extra}]')" for extra, names in by_extra.items())


def add_parser(sub) -> None:
    p = sub.add_parser("demo", help="generate a small synthetic set and compare every method")
    p.add_argument("--pairs", type=int, default=600)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", help="also keep the generated data here (.npz)")
    p.set_defaults(func=run)


def run(args) -> int:
    print(run_demo(n_pairs=args.pairs, seed=args.seed, out=args.out))
    return 0
