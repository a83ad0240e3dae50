"""``eil deploy``: run a policy on a robot (the sim or the real Franka) through the same
control loop as evaluation, logging every command and an observation summary per step.

The policy's action space, step and image size are checked against the robot and camera
before anything connects. ``dry_run`` computes and logs every command (IK, safety clamps
included) and sends none. Ctrl-C (and SIGTERM, through the CLI) stops the arm and
disconnects; the log written so far is kept. Every exchange with the arm has a deadline
(``DeployConfig``'s ``*_timeout_s``; motions: ``eil.hw.libfranka.motion_deadline_s``).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import Field

from eil import EilError
from eil.choices import ActionKind, CameraName, ChunkUse, Runtime
from eil.config import Strict, load_task_config
from eil.policy.agent import task_agent
from eil.robots.loop import Step, run_episode
from eil.robots.registry import make_robot
from eil.robots.trace import TaskTrace
from eil.runs import RunDir
from eil.stages.cameras import make_camera


class DeployConfig(Strict):
    robot: Literal["sim", "franka"] = "sim"
    policy: str = "random"
    task: str | None = None  # the scene (sim, sim camera); default: the policy's task
    host: str = "172.16.0.2"
    camera: CameraName | None = None  # default: sim for --robot sim
    max_steps: int | None = Field(None, ge=1)  # default: 1.2 x the task's demo length
    episodes: int = Field(1, ge=1, le=1000)  # trials, from scene seeds seed, seed + 1, ...
    dry_run: bool = False
    seed: int = 0
    action_space: ActionKind | None = None  # --policy random only
    image_size: int = Field(84, ge=16)  # --policy random only
    dynamics_factor: float = Field(0.1, gt=0, le=1)
    fk_tolerance_m: float = Field(0.005, gt=0)
    # deadlines talking to the arm (s): TCP connect, libfranka's handshake reply, franky's
    # whole connect; a motion's own bound follows from its distance and dynamics_factor
    connect_timeout_s: float = Field(3.0, gt=0, le=60)
    handshake_timeout_s: float = Field(5.0, gt=0, le=60)
    franky_connect_timeout_s: float = Field(10.0, gt=0, le=60)
    camera_serial: str | None = None
    runtime: Runtime = "auto"  # policy inference (policy/agent.py)
    chunks: ChunkUse = "ensemble"  # a chunked policy's (policy/agent.py)
    allow_incomplete: bool = False  # a policy whose training did not finish: warn, not refuse

    @property
    def camera_name(self) -> CameraName:
        """What films the scene: the sim's own camera on the sim, else ``camera`` (by
        default the RealSense)."""
        return "sim" if self.robot == "sim" else self.camera or "realsense"

    @property
    def real_scene(self) -> bool:
        """A scene a person sets up again by hand between trials (the sim's, and the sim
        camera's, come from each trial's seed)."""
        return self.camera_name == "realsense"


def build(cfg: DeployConfig, command_log: Path | None = None):
    """(agent, robot) for ``cfg``, checked against each other; nothing is connected yet."""
    agent, task = task_agent(
        cfg.policy,
        cfg.task,
        cfg.action_space or "continuous",
        cfg.image_size,
        seed=cfg.seed,
        runtime=cfg.runtime,
        chunks=cfg.chunks,
        allow_incomplete=cfg.allow_incomplete,
    )
    if cfg.robot == "sim":
        if cfg.camera not in (None, "sim"):
            raise EilError("--robot sim renders its own camera; drop --camera realsense")
        robot = make_robot(
            "sim", task=task, action_space=agent.action_space, image_size=agent.image_size
        )
    else:
        extra = {"serial": cfg.camera_serial} if cfg.camera_serial else {}
        camera = make_camera(cfg.camera_name, task, agent.image_size, **extra)
        robot = make_robot(
            "franka",
            host=cfg.host,
            camera=camera,
            action_space=agent.action_space,
            image_size=agent.image_size,
            dynamics_factor=cfg.dynamics_factor,
            fk_tolerance_m=cfg.fk_tolerance_m,
            command_log=command_log,
            connect_timeout_s=cfg.connect_timeout_s,
            handshake_timeout_s=cfg.handshake_timeout_s,
            franky_connect_timeout_s=cfg.franky_connect_timeout_s,
        )
    agent.check(robot)  # a mismatch is refused here, before any connection
    robot.dry_run = cfg.dry_run
    return agent, robot, task


def _step_record(i: int, step: Step) -> dict:
    a = step.applied
    action = step.action.tolist() if isinstance(step.action, np.ndarray) else int(step.action)
    return {
        "step": i,
        "action": action,
        "displacement": np.round(a.displacement, 5).tolist(),
        "target": np.round(a.target_pos, 5).tolist(),
        "joint_target": np.round(a.joint_target, 5).tolist(),
        "clamped": bool(a.clamped),
        "dry_run": bool(a.info.get("dry_run", False)),
        "ee_pos": np.round(step.obs.ee_pos, 5).tolist(),
        "rgb_mean": float(step.obs.rgb.mean()),
        "policy_ms": round(1000 * step.policy_s, 3),
        "act_ms": round(1000 * step.act_s, 3),
    }


def deploy(
    cfg: DeployConfig, out: Path, *, force: bool = False, on_step=None, before_episode=None
) -> dict:
    """Run ``cfg.episodes`` trials into ``out``; ``before_episode(k)`` (if given) is called
    before trial k's reset (a person setting a real scene up again, say)."""
    agent, robot, task = build(cfg, command_log=None)
    policy = None if cfg.policy == "random" else Path(cfg.policy)
    with RunDir(Path(out), force=force, inputs=(policy,)) as run:
        report = _deploy(cfg, run, agent, robot, task, on_step, before_episode)
        run.mark_complete()
    return report


def summary(trials: list[dict]) -> dict:
    """The whole deployment's figures from its trials': steps and clamped steps; success
    rate and mean minimum distance where every trial's scene measures them."""
    out = {
        "steps": sum(t["steps"] for t in trials),
        "clamped_steps": sum(t["clamped_steps"] for t in trials),
    }
    measured = [t["metrics"] for t in trials if "metrics" in t]
    if measured and len(measured) == len(trials):
        out["success_rate"] = float(np.mean([m["success"] for m in measured]))
        if all("min_distance" in m for m in measured):
            out["min_distance"] = float(np.mean([m["min_distance"] for m in measured]))
    return out


def _deploy(cfg: DeployConfig, run: RunDir, agent, robot, task: str, on_step, before) -> dict:
    if cfg.robot == "franka":
        robot.command_log = run.file("sent.jsonl")  # every command that reaches the arm
    run.write_json("config.json", cfg.model_dump())
    task_cfg = load_task_config(task)
    steps = cfg.max_steps or math.ceil(1.2 * task_cfg.episode_steps)
    log_file = run.file("steps.jsonl")
    count = {"n": 0, "episode": 0}

    def record(step: Step) -> None:
        with open(log_file, "a") as f:
            entry = {"episode": count["episode"], **_step_record(count["n"], step)}
            f.write(json.dumps(entry) + "\n")
        count["n"] += 1
        if on_step is not None:
            on_step(count["n"])

    report: dict = {
        "robot": cfg.robot,
        "task": task,
        "policy": cfg.policy,
        "camera": cfg.camera_name,
        "action_space": agent.action_space.kind,
        "runtime": agent.runtime,
        "chunks": cfg.chunks,
        "training": agent.training,
        "dry_run": cfg.dry_run,
    }
    trials: list[dict] = []
    trace = TaskTrace(robot.task)  # one for every trial: start() clears it
    try:
        with robot:
            for k in range(cfg.episodes):
                count["episode"] = k
                if before is not None:
                    before(k)
                trials.append(_trial(robot, agent, trace, cfg.seed + k, steps, record))
                run.log(f"trial {k}: {json.dumps(trials[-1])}")
    except KeyboardInterrupt:
        report |= {"interrupted": True, "trials": trials, **summary(trials)}
        report["steps"] = count["n"]  # the interrupted trial's steps too
        run.write_json("report.json", report)
        raise
    report |= summary(trials) | {"trials": trials}
    lat = [t["policy_ms"] for t in trials if t["policy_ms"] is not None]
    report["policy_ms"] = float(np.median(lat)) if lat else None
    if cfg.episodes == 1 and "metrics" in trials[0]:
        report["metrics"] = trials[0]["metrics"]
    run.write_json("report.json", report)
    run.log(f"deployed {cfg.policy} on {cfg.robot}: {report['steps']} steps, {cfg.episodes} trials")
    return report


def _trial(robot, agent, trace: TaskTrace, seed: int, max_steps: int, record) -> dict:
    """One trial from scene ``seed``: its steps, clamps, median policy latency (ms) and,
    where the robot has a task scene, its metrics."""
    obs = robot.reset(seed=seed)
    agent.reset()
    trace.start()

    def on(step: Step) -> None:
        record(step)
        trace.record(step)

    log = run_episode(robot, agent, obs, max_steps, on_step=on)
    lat = [s.policy_s for s in log.steps]
    trial = {
        "seed": seed,
        "steps": len(log),
        "clamped_steps": sum(s.applied.clamped for s in log.steps),
        "policy_ms": 1000 * float(np.median(lat)) if lat else None,
    }
    if robot.task is not None:  # a real scene has no ground truth to measure
        trial["metrics"] = trace.metrics(log)
    return trial
