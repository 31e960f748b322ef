"""Joint matching of multi-agent scenes, measured against independent pairwise matching.

``evaluate_joint`` runs the one engine (``protocol.evaluate``: the threshold fit on the
calibration runs, the pairwise answers), then, with the same prepared pairs and threshold, the
joint solver (``matchers/joint.py``) scene by scene. Both answers are measured alike:

- ``precision``, ``recall``, ``f1`` pooled over all agent pairs, with 95 % intervals over runs;
- ``cycle_consistency``: the share of agent triples whose three answers agree (in the union of
  their matches every connected group is complete and holds one object per agent at most);
- ``purity``: the share of objects whose identity's majority ground-truth id is their own;
  ``completeness``: the share of objects in the identity that holds most of their true object's
  views. Pairwise identities are the connected groups of all the scene's pairwise matches.
"""

from __future__ import annotations

import itertools
import time

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from coid.data.npz import PairSet, runs_text
from coid.data.types import DataError, common_ids
from coid.eval import metrics
from coid.eval.protocol import check_disjoint, evaluate, fit_threshold
from coid.matchers.joint import FLOOR, cluster, implied_matches

HEADLINES = ("pairwise", "joint")


def evaluate_joint(matcher, data: PairSet, calib: PairSet | None = None,
                   threshold: float | None = None, *, headline: str = "pairwise",
                   n_boot: int = 1000, seed: int = 0, show: bool = True) -> dict:
    """The summary with top-level ``pairwise`` and ``joint`` blocks; ``headline`` copies one
    block's precision, recall, f1 and ci95 to the top level. Each answer has its threshold fit
    on ``calib`` (the joint one by its own F1 there), else the given or stored one."""
    for ps in (data, calib):
        if ps is not None and not ps.multi_agent:
            raise DataError(f"{ps.source}: not a multi-agent set (no 'scene_id'): joint "
                            "matching needs scenes of three agents or more")
    t_joint = calib_f1 = None
    if calib is not None and threshold is None:  # one prepare of the calibration pairs for both
        check_disjoint(data, calib)
        cev = evaluate(matcher, calib, threshold=matcher.threshold, show=show, keep=True,
                       n_boot=0, breakdown=False)
        threshold = fit_threshold(matcher, cev.pairs, cev.prepared)["threshold"]
        t_joint, calib_f1 = fit_joint_threshold(matcher, group_scenes(cev))
        del cev
    ev = evaluate(matcher, data, None, threshold, show=show, keep=True, n_boot=0,
                  breakdown=False)
    t = ev.summary["threshold"]
    source = ev.summary["threshold_source"]
    if t_joint is None:
        t_joint, joint_source = t, source
    else:
        source = f"calibrated on runs {runs_text(calib.runs())} of {calib.source}"
        joint_source = f"fit by joint F1 on runs {runs_text(calib.runs())} of {calib.source}"
    scenes = group_scenes(ev)
    answers = {"pairwise": [], "joint": []}
    solve_s = 0.0
    for s in scenes:
        t0 = time.perf_counter()
        labels = joint_labels(matcher, s, t_joint)
        solve_s += time.perf_counter() - t0
        answers["joint"].append((s["run"], s["obs"], {
            key: implied_matches(labels, *key).pairs for key in s["prep"]}))
        answers["pairwise"].append((s["run"], s["obs"], s["pairwise"]))
    pair_s = len(ev.outcomes) / ev.summary["pairs_per_s"] if ev.outcomes else 0.0
    out = {"method": matcher.name, "threshold_name": matcher.threshold_name,
           "threshold": float(t), "threshold_source": source,
           "data": data.source, "runs": ev.summary["runs"], "n_scenes": len(scenes),
           "n_pairs": len(ev.outcomes), "headline": headline,
           "agents_per_scene": _spread([len(s["obs"]) for s in scenes])}
    counts = {}
    for name in HEADLINES:
        out[name], counts[name], runs = measure(answers[name], n_boot, seed)
    out["f1_gain"] = f1_gain(counts["pairwise"], counts["joint"], runs, n_boot, seed)
    out["joint"].update({"threshold": float(t_joint), "threshold_source": joint_source})
    if calib_f1 is not None:
        out["joint"]["calibration_f1"] = calib_f1
    # time: the pairwise answers' prepare and decide; joint adds its weights and clustering
    out["pairwise"]["seconds_per_scene"] = pair_s / max(len(scenes), 1)
    out["joint"]["seconds_per_scene"] = (pair_s + solve_s) / max(len(scenes), 1)
    out.update({k: out[headline][k] for k in ("precision", "recall", "f1", "ci95")
                if k in out[headline]})
    return out


def group_scenes(ev) -> list[dict]:
    """The kept pairs of an ``evaluate(..., keep=True)`` by scene: run, the agents'
    observations in agent order, and per agent pair (i, j) of that order the prepared output
    and the pairwise matches."""
    scenes: dict[int, dict] = {}
    for pair, prep, out in zip(ev.pairs, ev.prepared, ev.outcomes, strict=True):
        s = scenes.setdefault(pair.a.meta["scene_id"], {"run": pair.run, "by_agent": {},
                                                         "raw": []})
        ka, kb = pair.a.meta["agent_id"], pair.b.meta["agent_id"]
        s["by_agent"][ka], s["by_agent"][kb] = pair.a, pair.b
        s["raw"].append((ka, kb, prep, out.pred))
    for s in scenes.values():
        order = {k: i for i, k in enumerate(sorted(s["by_agent"]))}
        s["obs"] = [s["by_agent"][k] for k in sorted(s["by_agent"])]
        s["prep"] = {(order[a], order[b]): p for a, b, p, _ in s["raw"]}
        s["pairwise"] = {(order[a], order[b]): m for a, b, _, m in s["raw"]}
    return list(scenes.values())


def joint_labels(matcher, scene: dict, threshold: float, floor: float = FLOOR) -> list[np.ndarray]:
    weights = {key: matcher.pair_weights(p, threshold) for key, p in scene["prep"].items()}
    return cluster([len(o) for o in scene["obs"]], weights, floor)


def fit_joint_threshold(matcher, scenes: list[dict], floor: float = FLOOR) -> tuple[float, float]:
    """The threshold of ``matcher.grid()`` of the best pooled joint F1 on ``scenes`` (of
    ``group_scenes``; the first on ties), and that F1; ``floor``: the clustering's."""
    best = (-1.0, matcher.threshold)
    for t in matcher.grid():
        counts = np.zeros(3, np.int64)
        for s in scenes:
            labels = joint_labels(matcher, s, float(t), floor)
            for i, j in s["prep"]:
                pred = implied_matches(labels, i, j).pairs
                gt = common_ids(s["obs"][i].object_id, s["obs"][j].object_id)
                counts += (int(metrics.correct_flags(pred, gt).sum()), len(pred), len(gt))
        f1 = metrics.prf(*counts)[2]
        if f1 > best[0]:
            best = (f1, float(t))
    return best[1], best[0]


def _spread(v) -> dict:
    v = np.asarray(v, np.float64)
    return {"min": float(v.min()), "mean": float(v.mean()), "max": float(v.max())}


def f1_gain(before: np.ndarray, after: np.ndarray, runs: list, n_boot: int = 1000,
            seed: int = 0) -> dict:
    """F1 of ``after`` minus F1 of ``before`` ([P, 3] counts of the same pairs), with its 95 %
    interval over runs, both answers resampled by the same draws (paired)."""
    out = {"f1": metrics.pooled(after)[2] - metrics.pooled(before)[2]}
    _, rc = metrics.per_run(np.stack([before, after]), np.asarray(runs))
    if n_boot and rc.shape[-2] >= 2:
        out["ci95"] = metrics.bootstrap_f1_difference(rc, n_boot, seed)
    return out


def measure(scenes: list, n_boot: int = 1000, seed: int = 0) -> tuple[dict, np.ndarray, list]:
    """The figures of one kind of answer, its [P, 3] per-pair counts and their runs;
    ``scenes``: (run, [Observation per agent], {(i, j): [k, 2] matched index pairs}) each."""
    counts, runs, triples, agree = [], [], 0, 0
    pure = complete = n_obj = 0
    for run, obs, found in scenes:
        for (i, j), pred in sorted(found.items()):
            gt = common_ids(obs[i].object_id, obs[j].object_id)
            ok = metrics.correct_flags(pred, gt)
            counts.append((int(ok.sum()), len(pred), len(gt)))
            runs.append(run)
        for tri in itertools.combinations(range(len(obs)), 3):
            triples += 1
            agree += consistent(obs, found, tri)
        p, c, n = identity_scores(obs, found)
        pure, complete, n_obj = pure + p, complete + c, n_obj + n
    counts = np.asarray(counts, np.int64).reshape(-1, 3)
    p, r, f = metrics.pooled(counts)
    out = {"precision": p, "recall": r, "f1": f, "n_truth": int(counts[:, 2].sum()),
           "cycle_consistency": agree / triples if triples else None, "n_triples": triples,
           "purity": pure / n_obj if n_obj else None,
           "completeness": complete / n_obj if n_obj else None}
    if n_boot:
        out["ci95"] = metrics.bootstrap_runs(counts, np.array(runs), n_boot, seed)
        note = metrics.interval_note(len(set(runs)))
        if note:
            out["ci95_note"] = note
    return out, counts, runs


def _groups(sizes: list[int], found: dict, agents: tuple | None = None):
    """Connected groups of the matches ``found`` over the objects of ``agents`` (all by
    default): (group label per object, agent per object, offsets)."""
    agents = tuple(range(len(sizes))) if agents is None else agents
    off = dict(zip(agents, np.cumsum([0, *[sizes[k] for k in agents]])[:-1].tolist()))
    n = sum(sizes[k] for k in agents)
    rows, cols = [], []
    for (i, j), pred in found.items():
        if i in off and j in off and len(pred):
            rows.extend((np.asarray(pred)[:, 0] + off[i]).tolist())
            cols.extend((np.asarray(pred)[:, 1] + off[j]).tolist())
    graph = coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n))
    _, label = connected_components(graph, directed=False)
    agent = np.concatenate([np.full(sizes[k], k) for k in agents]) if n else np.zeros(0, int)
    return label, agent, off


def consistent(obs: list, found: dict, tri: tuple) -> bool:
    """Whether the three answers among agents ``tri`` agree: every connected group of their
    matches is complete (all its cross pairs matched) and holds one object per agent at most."""
    sizes = [len(o) for o in obs]
    label, agent, off = _groups(sizes, found, tri)
    n_edges = np.zeros(label.max() + 1 if len(label) else 0, np.int64)
    for (i, j), pred in found.items():
        if i in off and j in off and len(pred):
            np.add.at(n_edges, label[np.asarray(pred)[:, 0] + off[i]], 1)
    for g in range(len(n_edges)):
        members = agent[label == g]
        k = len(members)
        if len(set(members.tolist())) < k or n_edges[g] != k * (k - 1) // 2:
            return False
    return True


def identity_scores(obs: list, found: dict) -> tuple[int, int, int]:
    """(objects whose identity's majority true id is theirs, objects in the identity holding
    most of their true object, objects) of one scene."""
    label, _, _ = _groups([len(o) for o in obs], found)
    truth = np.concatenate([o.object_id for o in obs]).astype(np.int64)
    if len(truth) == 0:
        return 0, 0, 0
    _, t = np.unique(truth, return_inverse=True)
    table = np.zeros((label.max() + 1, t.max() + 1), np.int64)
    np.add.at(table, (label, t), 1)
    return int(table.max(1).sum()), int(table.max(0).sum()), len(truth)


def print_joint(args, matcher, data: PairSet, calib) -> int:
    """``coid evaluate`` on a multi-agent set: JSON, or one line per kind of answer."""
    from coid.data.jsonio import dumps

    if getattr(args, "protocol", "coid") != "coid" or args.batch_average or \
            args.save_predictions:
        raise DataError("a multi-agent set is evaluated with the coid protocol only (no "
                        "--protocol authors, --batch-average or --save-predictions)")
    s = evaluate_joint(matcher, data, calib, args.threshold,
                       headline="joint" if args.joint else "pairwise",
                       show=not args.no_progress)
    if args.json:
        print(dumps(s))
        return 0
    print(f"method      {s['method']}\ndata        {s['data']}  runs {s['runs']}  "
          f"({s['n_scenes']} scenes, {s['n_pairs']} agent pairs)\n"
          f"{s['threshold_name']:<11} {s['threshold']:.4g}  ({s['threshold_source']})")
    for name in sorted(HEADLINES, key=lambda k: k != s["headline"]):
        b = s[name]
        ci = b.get("ci95") or {}
        f1ci = f" [{ci['f1'][0]:.4f}, {ci['f1'][1]:.4f}]" if "f1" in ci else ""
        cyc = "-" if b["cycle_consistency"] is None else f"{b['cycle_consistency']:.4f}"
        print(f"{name:<11} P {b['precision']:.4f}  R {b['recall']:.4f}  F1 {b['f1']:.4f}{f1ci}"
              f"  cycle consistency {cyc}  purity {b['purity']:.4f}  completeness "
              f"{b['completeness']:.4f}  ({1000 * b['seconds_per_scene']:.1f} ms per scene)")
    return 0
