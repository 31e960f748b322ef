"""Every pair's matches and relative pose for a few matchers, to compare two checkouts.

    PYTHONPATH=src python scripts/answers.py ../shared/data/cad/cad-val.npz after.npz
    PYTHONPATH=/path/to/old/src python scripts/answers.py ../shared/data/cad/cad-val.npz before.npz
    python scripts/answers.py --compare before.npz after.npz   # prints how many arrays differ

``--runs 081-083`` answers those runs' pairs only; a network's answer is its matches and its Y
(``--methods dmgm gcn-gm``), compared within ``--atol`` (default 0: equal).

Issue 17's regression check: the O(n·m) pose code must leave every CAD answer unchanged.
"""

from __future__ import annotations

import argparse

import numpy as np

METHODS = ("gnss-consensus", "geometric-nognss", "coid", "coid-nognss")


def answers(data: str, methods=METHODS, runs: str | None = None) -> dict[str, np.ndarray]:
    from coid.data.npz import load
    from coid.matchers.registry import get_matcher

    pairs = list(load(data).select(runs).pairs())
    out = {}
    for name in methods:
        m = get_matcher(name)
        for k, prepared in enumerate(m.prepare_many(pairs)):
            found = m.decide(prepared, m.threshold_for(pairs[k]))
            out[f"{name}/{k}/pairs"] = found.pairs
            if not (isinstance(prepared, tuple) and isinstance(prepared[1], dict)):
                # a network's: its Y (and BDGM's row uncertainty)
                parts = prepared if isinstance(prepared, tuple) else (prepared,)
                for j, part in enumerate(parts):
                    out[f"{name}/{k}/Y{j}"] = getattr(part, "Y", part)
                continue
            pose = prepared[1].get("relative_pose", {})
            out[f"{name}/{k}/pose"] = np.array([pose.get("yaw_deg", 0.0), *pose.get("t", (0, 0))])
    return out


def same(a: np.ndarray, b: np.ndarray, atol: float) -> bool:
    if a.shape != b.shape or a.dtype.kind != "f" or not atol:
        return np.array_equal(a, b)
    return bool(np.allclose(a, b, rtol=0, atol=atol))


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("paths", nargs=2, help="DATA OUT.npz, or with --compare two answer files")
    p.add_argument("--compare", action="store_true")
    p.add_argument("--methods", nargs="+", default=list(METHODS), help="matchers to answer with")
    p.add_argument("--runs", help="only these runs' pairs (e.g. 081-083)")
    p.add_argument("--atol", type=float, default=0.0, help="--compare: float arrays within this")
    args = p.parse_args()
    if args.compare:
        a, b = (np.load(x) for x in args.paths)
        differ = sorted(set(a.files) ^ set(b.files)) + [
            k for k in a.files if k in b.files and not same(a[k], b[k], args.atol)]
        shown = f": {differ[:5]}" if differ else ""
        print(f"{len(a.files)} arrays, {len(differ)} differ{shown}")
        return 1 if differ else 0
    out = answers(args.paths[0], tuple(args.methods), args.runs)
    np.savez(args.paths[1], **out)
    print(f"wrote {args.paths[1]} ({len(out)} arrays)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
