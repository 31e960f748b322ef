"""Descriptive statistics of a pair set (``coid info``)."""

from __future__ import annotations

import numpy as np

from coid.data.encounter import ENCOUNTERS, encounter, pair_poses, viewpoint_change_deg
from coid.data.npz import PairSet
from coid.data.types import CLASS_NAMES, common_ids


def describe(ps: PairSet) -> dict:
    sizes = ps.graph_sizes()
    covisible, world_err, ranges = [], [], []
    labels, kinds, views = [], {}, []
    for pair in ps.pairs():
        poses = pair_poses(pair)
        kind = kinds.setdefault(encounter(pair, poses), [0, 0, 0])  # pairs, objects, covisible
        kind[0] += 1
        kind[1] += len(pair.a) + len(pair.b)
        if pair.a.object_id is not None and pair.b.object_id is not None:
            gt = common_ids(pair.a.object_id, pair.b.object_id)
            covisible.append(len(gt))
            kind[2] += len(gt)
            views.append(viewpoint_change_deg(pair, poses))
            if pair.a.pos_world is not None and len(gt):
                d = pair.a.pos_world[gt[:, 0], :2] - pair.b.pos_world[gt[:, 1], :2]
                world_err.append(np.linalg.norm(d, axis=1))
        for obs in (pair.a, pair.b):
            ranges.append(np.linalg.norm(obs.bev, axis=1))
            if obs.label is not None:
                labels.append(obs.label)

    def spread(v):
        v = np.asarray(v, np.float64)
        return {"min": float(v.min()), "mean": float(v.mean()), "median": float(np.median(v)),
                "max": float(v.max())} if v.size else None

    out = {"source": ps.source, "n_pairs": len(ps), "n_graphs": 2 * len(ps),
           "n_objects": int(sizes.sum()), "runs": ps.runs(),
           "objects_per_graph": spread(sizes.ravel()), "covisible_per_pair": spread(covisible),
           "range_m": spread(np.concatenate(ranges) if ranges else []),
           "feature_dim": int(ps.shapes.get("x", (0, 0))[1])}
    if world_err:
        out["world_error_of_true_matches_m"] = spread(np.concatenate(world_err))
    if labels:
        ids, counts = np.unique(np.concatenate(labels), return_counts=True)
        out["classes"] = {CLASS_NAMES.get(int(i), str(int(i))): int(c) for i, c in zip(ids, counts)}
    order = [k for k in (*ENCOUNTERS, "unknown") if k in kinds]
    out["encounters"] = {k: {"pairs": kinds[k][0], "objects_per_graph_mean": kinds[k][1] / 2
                             / kinds[k][0], "covisible_per_pair_mean": kinds[k][2] / kinds[k][0]}
                         for k in order}
    views = np.concatenate(views) if views else np.zeros(0)
    if views.size:
        out["viewpoint_change_deg"] = spread(views)
        out["viewpoint_change_deg"]["share_below_30"] = float((views < 30).mean())
    exact = _gnss_equals_clean(ps)
    if exact is not None:
        out["graphs_gnss_equals_clean_pose"] = exact
    runs = ps.pair_runs()[ps.index]
    r, c = np.unique(runs, return_counts=True)
    out["pairs_per_run"] = {str(k): int(v) for k, v in zip(r, c)}
    if ps.multi_agent:  # two-agent sets: one scene a pair, their figures as before
        scenes = ps.pair_scenes()[ps.index]
        graphs = np.unique(ps.pair_graphs[ps.index])
        agents = np.unique(ps.array("scene_id")[graphs], return_counts=True)[1]
        sizes = np.diff(ps.array("graph_ptr"))[graphs]
        out["n_graphs"], out["n_objects"] = int(len(graphs)), int(sizes.sum())
        out["objects_per_graph"] = spread(sizes)
        out["n_scenes"] = int(len(np.unique(scenes)))
        out["agents_per_scene"] = spread(agents)
    return out


def _gnss_equals_clean(ps: PairSet) -> int | None:
    """How many selected graphs have a GNSS pose equal to their true pose (no localisation error:
    an OpenCOOD frame whose predicted_ego_pos equals true_ego_pos), or None where the data holds
    no true pose."""
    if not (ps.has("gnss_pose") and ps.has("clean_pose")):
        return None
    graphs = np.unique(ps.pair_graphs[ps.index].ravel())
    d = np.abs(ps.array("gnss_pose")[graphs] - ps.array("clean_pose")[graphs])
    return int((d.reshape(len(graphs), -1).max(1) <= 1e-9).sum())


def _scenes_line(info: dict) -> str:
    a = info["agents_per_scene"]
    return (f"{'scenes':<24} {info['n_scenes']}  (agents per scene: min {a['min']:.0f}, "
            f"mean {a['mean']:.2f}, max {a['max']:.0f})")


def render(info: dict) -> str:
    def line(name, s, unit=""):
        if not s:
            return f"{name:<24} -"
        return (f"{name:<24} min {s['min']:.4g}  mean {s['mean']:.4g}  median {s['median']:.4g}"
                f"  max {s['max']:.4g}{unit}")

    runs = info["runs"]
    lines = [f"{info['source']}",
             f"{'pairs':<24} {info['n_pairs']}  ({info['n_graphs']} graphs, {info['n_objects']} "
             f"objects, features {info['feature_dim']} wide)",
             *([_scenes_line(info)] if "n_scenes" in info else []),
             f"{'runs':<24} {len(runs)}: " + ", ".join(f"{k} ({v})" for k, v in
                                                      info["pairs_per_run"].items()),
             line("objects per graph", info["objects_per_graph"]),
             line("covisible per pair", info["covisible_per_pair"]),
             line("range (bird's-eye)", info["range_m"], " m")]
    if "world_error_of_true_matches_m" in info:
        lines.append(line("world error, true pairs", info["world_error_of_true_matches_m"], " m"))
    if info.get("encounters"):
        n = info["n_pairs"]
        lines.append(f"{'encounters':<24} " + ", ".join(
            f"{k} {100 * v['pairs'] / n:.1f} % (objects {v['objects_per_graph_mean']:.2f}, "
            f"covisible {v['covisible_per_pair_mean']:.2f})"
            for k, v in info["encounters"].items()))
    if "viewpoint_change_deg" in info:
        v = info["viewpoint_change_deg"]
        lines.append(line("viewpoint change", v, " deg")
                     + f"  ({100 * v['share_below_30']:.1f} % below 30 deg)")
    exact = info.get("graphs_gnss_equals_clean_pose")
    if exact:
        lines.append(f"{'GNSS pose = true pose':<24} {exact} of {info['n_graphs']} graphs: no "
                     "localisation error in the data (OpenCOOD: predicted_ego_pos equals "
                     "true_ego_pos, or is absent); the importers' --gnss-noise XY,YAW adds one")
    if "classes" in info:
        total = sum(info["classes"].values())
        lines.append(f"{'classes':<24} " + ", ".join(
            f"{k} {v} ({100 * v / total:.1f} %)" for k, v in info["classes"].items()))
    return "\n".join(lines)
