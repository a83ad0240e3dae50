"""The results page's tables of single policies (``eil/stages/results.py``): ``eil eval``
folders (what each policy was trained with and on, and what it measured) and ``eil deploy``
folders (where it ran and its success over the trials), the paper's numbers beside ours."""

from __future__ import annotations

from pathlib import Path

from eil.runs import read_json, require_complete
from eil.stages.paper import PAPER_REAL_SUCCESS, PAPER_SUCCESS, mean_std, paper_mean_std


def _gripper_state(train: dict) -> str:
    if not train.get("use_state"):
        return "none"
    return "position, velocity" if train.get("state_velocity", True) else "position"


def _augmentation(train: dict) -> str:
    """A policy's training augmentation, as its training config records it (an older one
    that names no crop scale used 0.8)."""
    parts = [f"crop {train.get('crop_scale', 0.8):g}, colour"] if train.get("augment", True) else []
    parts += ["mirror"] if train.get("mirror") else []
    return ", ".join(parts) or "none"


def _chunk(train: dict, report: dict) -> str:
    """A policy's chunk of actions per frame, and how it acted on them where it has several
    (ACT's ensemble, or each chunk's first action)."""
    chunk = train.get("chunk", 1)
    return str(chunk) if chunk == 1 else f"{chunk} ({report.get('chunks', 'ensemble')})"


def evaluations_table(folders: list[Path]) -> str:
    """One row per ``eil eval`` folder: what its policy was trained with and on (the
    training record of its report) and what it measured, the paper's Oracle beside (for an
    RL or RIL-Co policy, the paper's RL or RIL-Co)."""
    head = ["evaluation", "task", "actions", "scenes", "trained on", "gripper state"]
    head += ["augmentation", "updates", "lr", "chunk"]
    head += ["success (%)"]
    head += ["paper Oracle (RL, RIL-Co)", "success at the end (%)", "min distance (cm)"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for folder in folders:
        require_complete(Path(folder), "eil results: evaluation")
        report = read_json(Path(folder) / "report.json")
        training = report.get("training") or {}
        train = training.get("train_config") or {}
        on = _trained_on(training)
        state_policy = {"rilco": "RIL-Co", "embedding": "RL"}.get(
            training.get("method") or training.get("reward")
        )
        if state_policy:  # acting in the sim (eil/stages/rl.py, rilco.py): its budget
            demos = training.get("demos") or training.get("goal_demos")
            on = f"{state_policy} ({training['algo'].upper()}), demos `{Path(demos).name}`"
        row = [
            f"`{Path(folder).name}`",
            report["task"],
            report.get("action_space", "-"),
            f"{report['seeds']} × {report['episodes']}",
            on,
            _gripper_state(train) if train else "-",
            _augmentation(train) if train else "-",
            str(train.get("steps") or "-"),
            f"{train['lr']:g}" if "lr" in train else "-",
            _chunk(train, report) if train else "-",
            mean_std(report.get("success_rate"), 100, 1),
            paper_mean_std(
                PAPER_SUCCESS.get(report["task"], {}).get(state_policy or "Oracle"), 1, 0
            ),
            mean_std(report.get("final_success_rate"), 100, 1),
            mean_std(report.get("min_distance"), 100, 2),
        ]
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)


def _trained_on(training: dict) -> str:
    """A policy's training data as its checkpoint records it: the file, its frames, and the
    selection that kept them."""
    data = training.get("data") or {}
    if not data:
        return "-"
    on = f"`{Path(data['path']).name}`, {training.get('train_frames')} frames"
    if training.get("selection"):
        on += f" kept by `{Path(training['selection']).name}`"
    return on


def is_deploy_folder(folder: Path) -> bool:
    """An ``eil deploy`` folder (its report lists trials)."""
    report = Path(folder) / "report.json"
    return report.is_file() and "trials" in read_json(report)


def deployments_table(folders: list[Path]) -> str:
    """One row per ``eil deploy`` folder: where it ran, what its policy was trained on, the
    success over its trials, and the paper's Table 4 (the real arm) beside it."""
    head = ["deployment", "task", "robot", "camera", "actions", "policy trained on"]
    head += ["trials", "success (%)", "paper Table 4 (%)", "min distance (cm)", "clamped steps"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for folder in folders:
        require_complete(Path(folder), "eil results: deployment")
        report = read_json(Path(folder) / "report.json")
        training = report.get("training") or {}
        method = "EIL" if training.get("selection") else "BC" if training.get("data") else None
        config = read_json(Path(folder) / "config.json")
        robot = report["robot"] + (f" at {config['host']}" if report["robot"] == "franka" else "")
        rate, dist = report.get("success_rate"), report.get("min_distance")
        row = [
            f"`{Path(folder).name}`",
            report["task"],
            robot,
            report.get("camera") or ("sim" if report["robot"] == "sim" else "realsense"),
            report.get("action_space", "-"),
            _trained_on(training) if method else str(report["policy"]),
            str(len(report["trials"])),
            "-" if rate is None else f"{100 * rate:.0f}",
            paper_mean_std(PAPER_REAL_SUCCESS.get(report["task"], {}).get(method), 1, 0),
            "-" if dist is None else f"{100 * dist:.2f}",
            str(report["clamped_steps"]),
        ]
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)
