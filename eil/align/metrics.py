"""How well a selection removes extraneous frames, against ground-truth labels."""

from __future__ import annotations

import numpy as np

from eil import EilError


def _counts(keep: np.ndarray, extraneous: np.ndarray) -> dict:
    dropped = ~keep
    return {
        "frames": int(len(keep)),
        "extraneous": int(extraneous.sum()),
        "kept": int(keep.sum()),
        "kept_extraneous": int((keep & extraneous).sum()),
        "kept_task": int((keep & ~extraneous).sum()),
        "dropped_extraneous": int((dropped & extraneous).sum()),
        "dropped": int(dropped.sum()),
    }


def _ratios(c: dict) -> dict:
    def ratio(a, b):
        return a / b if b else float("nan")

    task = c["frames"] - c["extraneous"]
    precision = ratio(c["dropped_extraneous"], c["dropped"])
    recall = ratio(c["dropped_extraneous"], c["extraneous"])
    f1 = (
        2 * precision * recall / (precision + recall)
        if precision + recall > 0  # NaN compares false: stays NaN below
        else float("nan")
    )
    return {
        **c,
        "extraneous_share_before": ratio(c["extraneous"], c["frames"]),
        "extraneous_share_after": ratio(c["kept_extraneous"], c["kept"]),
        "task_kept": ratio(c["kept_task"], task),
        "precision": precision,
        "recall": recall,
        "f1": f1,
    }


def selection_metrics(keep: list[np.ndarray], extraneous: list[np.ndarray]) -> dict:
    """Per-demo and overall counts and shares; "dropped" is scored against "extraneous"
    (precision, recall, F1)."""
    if len(keep) != len(extraneous):
        raise EilError(f"selection has {len(keep)} demos, the labels {len(extraneous)}")
    per_demo = []
    for i, (k, x) in enumerate(zip(keep, extraneous, strict=True)):
        if k.shape != x.shape:
            raise EilError(f"demo_{i}: selection has {k.shape[0]} frames, labels {x.shape[0]}")
        per_demo.append(_ratios(_counts(k.astype(bool), x.astype(bool))))
    total = {key: sum(d[key] for d in per_demo) for key in _counts(keep[0], extraneous[0])}
    return {"overall": _ratios(total), "per_demo": per_demo}


def format_table(rows: dict[str, dict]) -> str:
    """Markdown table of overall metrics, one row per named selection."""
    cols = ["method", "frames", "extraneous", "extraneous share", "task frames kept"]
    cols += ["precision", "recall", "F1"]
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for name, m in rows.items():
        before, after = m["extraneous_share_before"], m["extraneous_share_after"]
        cells = [
            name,
            f"{m['frames']} -> {m['kept']}",
            f"{m['extraneous']} -> {m['kept_extraneous']}",
            f"{100 * before:.1f} % -> {100 * after:.1f} %",
            f"{100 * m['task_kept']:.1f} %",
            *(f"{m[key]:.3f}" for key in ("precision", "recall", "f1")),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)
