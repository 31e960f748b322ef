"""Plain-text renderings of evaluation summaries: one method's block, a Markdown table."""

from __future__ import annotations

import logging

from coid.data.jsonio import dumps

log = logging.getLogger("coid")

# keys of the one-line JSON a scripted caller reads (coid evaluate --json)
JSON_KEYS = ("method", "protocol", "n_pairs", "precision", "recall", "f1", "auc",
             "auc_all_entries", "threshold", "threshold_name", "threshold_source", "pairs_per_s",
             "ci95", "pose",
             "ci95_note", "batch_averaged", "pooled", "by_class", "by_range", "by_encounter",
             "calibration_f1", "data", "runs")


def to_json(summary: dict) -> str:
    return dumps({k: summary[k] for k in JSON_KEYS if k in summary})


def warn_intervals(summary: dict) -> None:
    """One warning where the summary's intervals are missing or rough (few runs)."""
    note = summary.get("ci95_note")
    if note:
        what = f"no 95 % interval over runs: {note}" if summary.get("ci95") is None else note
        log.warning("warning: %s: %s", summary["method"], what)


def _ci(summary: dict, key: str) -> str:
    if "ci95" in summary and summary["ci95"] is None:
        return f" {summary.get('ci95_note', 'n/a')}"
    ci = (summary.get("ci95") or {}).get(key)
    return f" [{ci[0]:.3f}, {ci[1]:.3f}]" if ci else ""


def describe(s: dict) -> str:
    """A human-readable block for one method."""
    lines = [
        f"method      {s['method']}",
        f"data        {s['data']}  runs {s['runs']}  ({s['n_pairs']} pairs, "
        f"{s['n_truth']} true correspondences)",
        f"{s['threshold_name']:<11} {s['threshold']:.4g}  ({s['threshold_source']})",
        f"precision   {s['precision']:.4f}{_ci(s, 'precision')}",
        f"recall      {s['recall']:.4f}{_ci(s, 'recall')}",
        f"F1          {s['f1']:.4f}{_ci(s, 'f1')}"
        + ("   (95 % bootstrap over runs)" if s.get("ci95") else ""),
        f"AUC         {s['auc']:.4f}  (retrieved matches ranked by confidence; "
        f"every score entry ranked, as the authors did: {s['auc_all_entries']:.4f})",
        f"speed       {s['pairs_per_s']:.0f} pairs/s",
    ]
    if s.get("protocol") == "authors":
        pl = s["pooled"]
        lines.insert(1, "protocol    authors' (P, R per batch of 500 pairs averaged, "
                     "F1 = 2·P̄·R̄/(P̄+R̄); threshold swept on these pairs)")
        lines.append(f"pooled      P {pl['precision']:.4f}  R {pl['recall']:.4f}  "
                     f"F1 {pl['f1']:.4f}  (coid's pooled rates at the same threshold)")
    if "batch_averaged" in s:
        b = s["batch_averaged"]
        lines.append(f"per-500     P {b['precision']:.4f}  R {b['recall']:.4f}  F1 {b['f1']:.4f}"
                     "  (P and R averaged over batches of 500 pairs, F1 of the two means, as the "
                     "authors' code)")
    if "pose" in s:
        from coid.eval.pose import describe as pose_lines

        lines.extend(pose_lines(s["pose"]))
    for title, key in (("by class", "by_class"), ("by range", "by_range"),
                       ("by encounter", "by_encounter")):
        parts = [f"{k}: F1 {v['f1']:.3f} (n={v['n_truth']})" for k, v in s.get(key, {}).items()]
        if parts:
            lines.append(f"{title:<11} " + ", ".join(parts))
    return "\n".join(lines)


def _threshold(s: dict) -> str:
    return threshold_text(s.get("threshold_label", s["threshold_name"]), s["threshold"])


def threshold_text(label: str, value: float) -> str:
    """A threshold with its unit, from the matcher's ``threshold_label``: ``gate 7.75 m``,
    ``p_min 0.35 (match probability)``."""
    name, _, unit = label.partition(" (")
    unit = unit.rstrip(")")
    if unit == "m":
        return f"{name} {value:.3g} m"
    return f"{name} {value:.3g}" + (f" ({unit})" if unit else "")


def markdown_table(summaries: list[dict]) -> str:
    head = ("| method | precision | recall | F1 | F1 95 % CI | AUC | threshold | pairs/s |\n"
            "|---|---|---|---|---|---|---|---|")
    rows = []
    for s in summaries:
        ci = (s.get("ci95") or {}).get("f1")
        ci_text = f"{ci[0]:.3f}-{ci[1]:.3f}" if ci else s.get("ci95_note", "") if \
            "ci95" in s else ""
        rows.append(f"| {s['method']} | {s['precision']:.3f} | {s['recall']:.3f} | {s['f1']:.3f} "
                    f"| {ci_text} | {s['auc']:.3f} | {_threshold(s)} "
                    f"| {s['pairs_per_s']:.0f} |")
    return "\n".join([head, *rows])
