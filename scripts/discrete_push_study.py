"""Why a clone of the discrete Push expert fails: three measurements, judged as ``eil eval``
judges (success within the time limit, the evaluation's scenes), printed as Markdown.

- ``by-push REPORT ...``: ``eil eval`` reports' success split by the pushes each scene needs
  (the discrete expert pushes along x until the cube is within ``discrete_stop_m`` of the
  goal along it, then along y): one push along +x, -x, +y or -y, or two.
- ``state-clone``: the expert cloned from privileged state (gripper, cube and goal
  positions; an MLP on 40 perfect demos by default): whether the expert can be copied from
  that many demos at all, before any image. ``--relative`` gives the MLP the offsets the
  expert decides by (gripper - cube, goal - cube, the gripper's height) in place of the
  positions in the base frame; ``--mirror`` adds each demo seen in the robot's xz plane.
- ``rollout POLICY``: a trained policy's own rollouts with the expert's move for the same
  frame beside each of its moves: which moves it gets wrong, and how many failed episodes
  loop (a move and its reverse, again and again).
- ``returns``: for run seeds of ``eil run``, the demos it collects (held-out perfect and
  extraneous ones): the share of the clean frames in returns at each closure
  (``eil/align/returns.py``; any is a false one), and what dropping the returns leaves,
  scored by the labels (extraneous share left, task frames kept).

    python scripts/discrete_push_study.py by-push EVAL/report.json [EVAL/report.json ...]
    python scripts/discrete_push_study.py state-clone [--demos 40] [--relative] [--mirror]
    python scripts/discrete_push_study.py rollout POLICY [--episodes 50]
    python scripts/discrete_push_study.py returns [--seeds 0 1 2]

The state clone sees privileged state, which no eil policy does: it is a yardstick for the
expert, not a method.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from collections import Counter
from pathlib import Path

import numpy as np
import torch
from torch import nn

from eil.align.metrics import selection_metrics
from eil.align.returns import ReturnsConfig, dataset_returns, gripper_paths, returns_share
from eil.config import load_task_config
from eil.data.dataset import Dataset
from eil.policy.agent import PolicyAgent
from eil.policy.augment import MIRRORED_MOVES
from eil.robots.actions import DISCRETE_MOVES, ActionSpace
from eil.robots.loop import run_episode
from eil.robots.registry import make_robot
from eil.robots.task import TaskState
from eil.robots.trace import TaskTrace
from eil.seeding import episode_seeds
from eil.sim.experts import Demonstrator, PushExpert, make_expert
from eil.stages.collect import collect, make_config
from eil.stages.evaluate import EVAL_SEED_BASE, EvalConfig
from eil.stages.profile import load_profile
from eil.stages.run import collection_seeds

TASK = "push"
COLLECT_SEED = 1000  # the perfect demos' collection seed of `eil run`
EVAL = EvalConfig(task=TASK)  # eil eval's time limit and scenes per evaluation seed
LETTERS = "".join(move[0].upper() for move in DISCRETE_MOVES)  # F B L R U D
REVERSE = {0: 1, 1: 0, 2: 3, 3: 2, 4: 5, 5: 4}  # each move's opposite
LOOP_REVERSALS = 6  # a failed episode with more reversals than this loops
CLONE_UPDATES, CLONE_BATCH, CLONE_LR = 4000, 64, 1e-3


def pushes(cube: np.ndarray, goal: np.ndarray, stop_m: float) -> str:
    """The pushes the discrete expert plans from this scene's start, e.g. "+x then y": its
    first axis, and whether the cube is still ``stop_m`` off along the other once that push
    has brought it under ``stop_m`` along the first."""
    d = goal[:2] - cube[:2]
    first = PushExpert.push_axis(d, stop_m)
    after = d.copy()
    after[first] = 0.0
    second = PushExpert.push_axis(after, stop_m)
    sign = "+" if d[first] > 0 else "-"
    return f"{sign}{'xy'[first]} " + ("only" if second is None else f"then {'xy'[second]}")


def by_push(reports: list[Path]) -> list[str]:
    """One row per kind of scene, one column per report (the same scenes in each)."""
    cfg = load_task_config(TASK)
    robot = make_robot("sim", task=TASK, image_size=32)
    kinds: dict[int, str] = {}
    with robot:
        for ep in json.loads(reports[0].read_text())["per_episode"]:
            robot.reset(seed=ep["scene_seed"])
            state = robot.task.state()
            kinds[ep["scene_seed"]] = pushes(state.object_pos, state.goal, cfg.discrete_stop_m)
    columns = []
    for report in reports:
        won: dict[str, list[bool]] = {}
        for ep in json.loads(report.read_text())["per_episode"]:
            if ep["scene_seed"] not in kinds:
                raise SystemExit(f"{report}: scenes other than those of {reports[0]}")
            won.setdefault(kinds[ep["scene_seed"]], []).append(ep["success"])
        columns.append(won)
    head = " | ".join(f"`{r.parent.name}`" for r in reports)
    rows = [f"| pushes the scene needs | scenes | {head} |", "|---|---|" + "---|" * len(reports)]
    for kind in sorted(columns[0]):
        cells = " | ".join(f"{100 * np.mean(c[kind]):.0f} %" for c in columns)
        rows.append(f"| {kind} | {len(columns[0][kind])} | {cells} |")
    return rows


def features(ee: np.ndarray, state: TaskState, relative: bool) -> np.ndarray:
    cube, goal = state.object_pos, state.goal
    if relative:
        return np.concatenate([ee[2:], ee - cube, goal - cube]).astype(np.float32)
    return np.concatenate([ee, goal, cube, ee - cube, goal - cube]).astype(np.float32)


def mirrored(ee: np.ndarray, state: TaskState) -> tuple[np.ndarray, TaskState]:
    flip = np.array([1.0, -1.0, 1.0])
    return ee * flip, TaskState(goal=state.goal * flip, object_pos=state.object_pos * flip)


class Beside:
    """A policy whose moves are recorded beside the expert's for the same frame."""

    def __init__(self, policy, robot):
        self.policy, self.robot = policy, robot
        self.expert = make_expert(robot.task, robot.action_space)
        self.moves: list[tuple[int | None, int]] = []

    def reset(self) -> None:
        self.expert.reset()
        self.moves = []

    def __call__(self, obs):
        action, info = self.policy(obs)
        d = self.expert.displacement(obs.ee_pos.astype(np.float64), self.robot.task.state())
        # the expert's move for this frame alone: done is not carried to the next
        wanted = None if self.expert.done else int(self.robot.action_space.from_displacement(d))
        self.expert.done = False
        self.moves.append((wanted, int(action)))
        return action, info


def rollouts(robot, policy, episodes: int) -> tuple[list[bool], list[list]]:
    """Success and (expert, policy) moves of the first ``episodes`` of eil eval's scenes (its
    evaluation seeds in turn, ``EVAL.episodes`` scenes each)."""
    steps = load_task_config(TASK).episode_length(EVAL.length_factor)
    beside, trace = Beside(policy, robot), TaskTrace(robot.task)
    success, moves = [], []
    for i in range(episodes):
        seed, index = divmod(i, EVAL.episodes)
        obs = robot.reset(seed=episode_seeds(EVAL_SEED_BASE + seed, index)[0])
        beside.reset()
        trace.start()
        log = run_episode(robot, beside, obs, steps, on_step=trace.record, hold=True)
        success.append(bool(trace.metrics(log)["success"]))
        moves.append(beside.moves)
    return success, moves


def summary(success: list[bool], moves: list[list]) -> list[str]:
    wrong = Counter(
        (LETTERS[w], LETTERS[a]) for ep in moves for w, a in ep if w is not None and w != a
    )
    failed = [ep for ok, ep in zip(success, moves, strict=True) if not ok]
    loops = sum(
        sum(REVERSE[a] == b for (_, a), (_, b) in zip(ep, ep[1:], strict=False)) > LOOP_REVERSALS
        for ep in failed
    )
    agree = [w == a for ep in moves for w, a in ep if w is not None]
    common = ", ".join(f"{w}->{a} {n}" for (w, a), n in wrong.most_common(6))
    return [
        f"- success: {sum(success)} of {len(success)} ({100 * np.mean(success):.1f} %)",
        f"- the policy's move is the expert's in {100 * np.mean(agree):.1f} % of its frames",
        f"- failed episodes that loop (over {LOOP_REVERSALS} reversals): {loops} of {len(failed)}",
        f"- wrong moves, expert -> policy (F B L R U D = +x -x +y -y +z -z): {common}",
    ]


def state_clone(demos: int, relative: bool, mirror: bool, episodes: int) -> list[str]:
    space = ActionSpace("discrete", load_task_config(TASK).step_m["discrete"])
    robot = make_robot("sim", task=TASK, image_size=32, action_space=space)
    x, y = [], []
    with robot:
        teacher = Demonstrator(robot, None)
        for i in range(demos):
            scene, rng = episode_seeds(COLLECT_SEED, i)
            obs = robot.reset(seed=scene)
            teacher.reset(rng)
            while (action := teacher(obs)[0]) is not None:
                state, move = robot.task.state(), int(action)
                views = [(obs.ee_pos, state, move)]
                if mirror:
                    views.append((*mirrored(obs.ee_pos, state), int(MIRRORED_MOVES[move])))
                for ee, seen, label in views:
                    x.append(features(ee, seen, relative))
                    y.append(label)
                robot.act(action)
                obs = robot.observe()
        net, mean, std = _fit(np.array(x), np.array(y))

        def policy(obs):
            f = torch.from_numpy(features(obs.ee_pos, robot.task.state(), relative))
            with torch.no_grad():
                return np.int64(net((f[None] - mean) / std).argmax()), {}

        success, moves = rollouts(robot, policy, episodes)
    inputs = "offsets" if relative else "positions"
    head = (
        f"- {demos} perfect demos ({len(y)} frames{', mirrored too' if mirror else ''}), {inputs}"
    )
    return [head, *summary(success, moves)]


def _fit(x: np.ndarray, y: np.ndarray):
    torch.manual_seed(0)
    xs, ys = torch.from_numpy(x), torch.from_numpy(y)
    mean, std = xs.mean(0), xs.std(0) + 1e-6
    net = nn.Sequential(
        nn.Linear(x.shape[1], 256), nn.ReLU(), nn.Linear(256, 256), nn.ReLU(), nn.Linear(256, 6)
    )
    opt = torch.optim.Adam(net.parameters(), CLONE_LR)
    for _ in range(CLONE_UPDATES):
        idx = torch.randint(len(ys), (CLONE_BATCH,))
        loss = nn.functional.cross_entropy(net((xs[idx] - mean) / std), ys[idx])
        opt.zero_grad()
        loss.backward()
        opt.step()
    return net, mean, std


def policy_rollouts(path: Path, episodes: int) -> list[str]:
    agent = PolicyAgent.load(path)
    robot = make_robot(
        "sim", task=TASK, action_space=agent.action_space, image_size=agent.image_size
    )
    agent.check(robot)
    with robot:
        success, moves = rollouts(robot, agent, episodes)
    return [f"- policy {path}", *summary(success, moves)]


def returns(seeds: list[int]) -> list[str]:
    """Per run seed, as ``eil run --profile quick`` collects: the clean demos' share of
    frames in returns at each closure, and the extraneous demos' returns at the closure eil
    calibrates, against their labels."""
    config, rows, quick = ReturnsConfig(), [], load_profile("quick").collect
    with tempfile.TemporaryDirectory() as tmp:
        for seed in seeds:
            at = collection_seeds(seed, EVAL.seeds)
            sets = {
                "heldout": (quick.heldout_episodes, True),
                "extraneous": (quick.episodes, False),
            }
            files = {}
            for name, (episodes, perfect) in sets.items():
                cfg = make_config(
                    TASK, episodes=episodes, perfect=perfect, action_space="discrete", seed=at[name]
                )
                files[name] = collect(cfg, Path(tmp) / f"{name}-{seed}.h5", workers=2)
            clean = gripper_paths(files["heldout"])
            shares = ", ".join(
                f"{c}: {100 * returns_share(clean, config, c):.1f} %" for c in config.closures
            )
            found = dataset_returns(files["extraneous"], config, files["heldout"])
            with Dataset(files["extraneous"]) as ds:
                labels = [ep.extraneous for ep in ds]
                wins = sum(bool(ep.attrs["success"]) for ep in ds)
            m = selection_metrics([~r for r in found.masks], labels)["overall"]
            rows += [
                f"- run seed {seed}: clean frames in returns (closure: share) {shares}",
                f"  - returns dropped at closure {found.closure}: extraneous left "
                f"{100 * m['extraneous_share_after']:.1f} %, task frames kept "
                f"{100 * m['task_kept']:.1f} % (extraneous before "
                f"{100 * m['extraneous_share_before']:.1f} %; "
                f"{wins} of {quick.episodes} demos succeed)",
            ]
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="study", required=True)
    sub.add_parser("by-push").add_argument("reports", type=Path, nargs="+")
    clone = sub.add_parser("state-clone")
    clone.add_argument("--demos", type=int, default=40)
    clone.add_argument("--relative", action="store_true")
    clone.add_argument("--mirror", action="store_true")
    clone.add_argument("--episodes", type=int, default=150)
    roll = sub.add_parser("rollout")
    roll.add_argument("policy", type=Path)
    roll.add_argument("--episodes", type=int, default=50)
    sub.add_parser("returns").add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    args = parser.parse_args()
    if args.study == "by-push":
        rows = by_push(args.reports)
    elif args.study == "state-clone":
        rows = state_clone(args.demos, args.relative, args.mirror, args.episodes)
    elif args.study == "returns":
        rows = returns(args.seeds)
    else:
        rows = policy_rollouts(args.policy, args.episodes)
    print("\n".join(rows))


if __name__ == "__main__":
    main()
