"""Evaluation on the sim (paper 4.1): S seeds x N episodes of 1.2 x the task's demo length,
through the shared control loop; success rate and minimum distance as mean +- std over
seeds (Stir: orbit deviation and success), JSON and a markdown table, rollout videos."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
from pydantic import Field

from eil.choices import ActionKind, ChunkUse, Render, Runtime, TaskName
from eil.config import GoalTaskConfig, Strict, load_task_config
from eil.data.video import write_episode_video
from eil.policy.agent import task_agent
from eil.robots.loop import run_episode
from eil.robots.registry import make_robot
from eil.robots.trace import TaskTrace
from eil.runs import RunDir
from eil.seeding import episode_seeds

EVAL_SEED_BASE = 1_000_003  # scenes no collection seed (0, 1, ... or 1000) produces


class EvalConfig(Strict):
    task: TaskName = "reach"
    policy: str = "random"
    episodes: int = Field(50, ge=1)
    seeds: int = Field(3, ge=1)
    videos: int = Field(0, ge=0)
    length_factor: float = Field(1.2, gt=0)
    action_space: ActionKind | None = None  # for --policy random (a trained policy knows its own)
    image_size: int = Field(84, ge=16)
    render: Render = "fast"
    runtime: Runtime = "auto"  # policy inference (agent.py)
    chunks: ChunkUse = "ensemble"  # a chunked policy's (agent.py)
    allow_incomplete: bool = False  # a policy whose training did not finish: warn, not refuse


def _summary(values: list[float]) -> dict:
    a = np.asarray(values, dtype=float)
    return {"mean": float(a.mean()), "std": float(a.std()), "per_seed": a.tolist()}


def evaluate(
    cfg: EvalConfig,
    out: Path,
    *,
    force: bool = False,
    on_episode: Callable[[int], None] | None = None,
) -> dict:
    task_cfg = load_task_config(cfg.task)
    agent, _ = task_agent(
        cfg.policy,
        cfg.task,
        cfg.action_space,
        cfg.image_size,
        runtime=cfg.runtime,
        chunks=cfg.chunks,
        allow_incomplete=cfg.allow_incomplete,
    )
    robot = make_robot(
        "sim",
        task=task_cfg,
        action_space=agent.action_space,
        image_size=agent.image_size,
        render=cfg.render,
    )
    agent.check(robot)  # before connecting: a mismatch never reaches the robot
    policy_path = None if cfg.policy == "random" else Path(cfg.policy)
    with RunDir(out, force=force, inputs=(policy_path,)) as run:
        report = _rollouts(cfg, run, robot, agent, task_cfg, on_episode)
        run.mark_complete()
    return report


def _rollouts(cfg: EvalConfig, run: RunDir, robot, agent, task_cfg, on_episode) -> dict:
    steps = task_cfg.episode_length(cfg.length_factor)
    per_seed: list[list[dict]] = []
    latencies = []
    trace = TaskTrace(robot.task)  # no render: cheap to record at every step
    with robot:
        for s in range(cfg.seeds):
            episodes = []
            for i in range(cfg.episodes):
                scene_seed, _ = episode_seeds(EVAL_SEED_BASE + s, i)
                obs = robot.reset(seed=scene_seed)
                agent.reset()
                trace.start()
                # in the sim a refused command holds the arm, as in RL's training env
                log = run_episode(robot, agent, obs, steps, on_step=trace.record, hold=True)
                m = trace.metrics(log)
                refused = sum("refused" in st.info for st in log.steps)
                m.update(seed=s, episode=i, scene_seed=scene_seed, steps=len(log), refused=refused)
                episodes.append(m)
                latencies += [st.policy_s for st in log.steps]
                if s == 0 and i < cfg.videos:
                    frames = np.stack([st.obs.rgb for st in log.steps] + [log.final_obs.rgb])
                    write_episode_video(frames, None, run.file(f"rollout_{i:02d}.mp4"))
                if on_episode is not None:
                    on_episode(s * cfg.episodes + i)
            per_seed.append(episodes)
    report = {
        "task": cfg.task,
        "policy": cfg.policy,
        "action_space": agent.action_space.kind,
        "episodes": cfg.episodes,
        "seeds": cfg.seeds,
        "max_steps": steps,
        "success_rate": _summary([np.mean([e["success"] for e in eps]) for eps in per_seed]),
        "min_distance": _summary([np.mean([e["min_distance"] for e in eps]) for eps in per_seed]),
        "policy_ms": 1000 * float(np.median(latencies)) if latencies else None,
        "refused_steps": sum(e["refused"] for eps in per_seed for e in eps),
        "runtime": agent.runtime,
        "chunks": cfg.chunks,
        "training": agent.training,
        "per_episode": [e for eps in per_seed for e in eps],
    }
    if isinstance(task_cfg, GoalTaskConfig):  # Reach, Push: the stricter reading as well
        report["success_at"] = task_cfg.success_at
        report["final_success_rate"] = _summary(
            [np.mean([e["success_final"] for e in eps]) for eps in per_seed]
        )
    if cfg.task == "stir":
        report["deviation"] = _summary([np.mean([e["deviation"] for e in eps]) for eps in per_seed])
    run.write_json("config.json", cfg.model_dump())
    run.write_json("report.json", report)
    run.file("table.md").write_text(format_results({cfg.policy: report}) + "\n")
    return report


SUMMARIES = ("success_rate", "final_success_rate", "min_distance", "deviation")


def over_training_seeds(reports: list[dict]) -> dict:
    """One method's figures from the reports of its policies trained from different seeds:
    per figure the mean and std over the policies of each one's mean over its evaluation
    seeds (``per_seed``: one value per policy), and ``eval_std``, the mean of their spreads
    over evaluation seeds. One report is returned as it is."""
    if len(reports) == 1:
        return reports[0]
    out = {"training_seeds": len(reports)}
    for key in SUMMARIES:
        if all(key in r for r in reports):
            out[key] = {
                **_summary([r[key]["mean"] for r in reports]),
                "eval_std": float(np.mean([r[key]["std"] for r in reports])),
            }
    return out


def _pm(s: dict, scale: float = 1.0, digits: int = 1) -> str:
    return f"{scale * s['mean']:.{digits}f} +- {scale * s['std']:.{digits}f}"


def format_results(reports: dict[str, dict], extraneous: dict[str, str] | None = None) -> str:
    """Markdown table in the paper's format: success (%) and minimum distance (cm), mean +-
    std over seeds (Reach, Push: success at the last step as well; Stir: deviation (cm));
    optionally the extraneous share."""
    stir = any("deviation" in r for r in reports.values())
    final = any("final_success_rate" in r for r in reports.values())
    cols = ["method", "success (%)", "min distance (cm)"]
    cols += ["success at the end (%)"] if final else []
    cols += ["deviation (cm)"] if stir else []
    cols += ["extraneous share"] if extraneous else []
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for name, r in reports.items():
        cells = [name, _pm(r["success_rate"], 100), _pm(r["min_distance"], 100, 2)]
        if final:
            cells.append(_pm(r["final_success_rate"], 100) if "final_success_rate" in r else "-")
        if stir:
            cells.append(_pm(r["deviation"], 100, 2) if "deviation" in r else "-")
        if extraneous:
            cells.append(extraneous.get(name, "-"))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)
