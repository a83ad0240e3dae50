"""Teleoperated collection (paper 4.2): a person drives the arm with the six discrete moves
from the keyboard, optionally marking extraneous stretches; episodes are written in the same
dataset format as scripted sim collection.

Keys (one key press = one command; ``--teleop replay FILE`` reads the same keys from a file,
whitespace-separated, which is how this is tested):

    w / s   front / back   (+x / -x)        e      start / end an extraneous stretch
    a / d   left / right   (+y / -y)        p      pause / resume (no commands sent)
    r / f   up / down      (+z / -z)        n      finish the episode (keep it)
                                            x      discard the episode
                                            q      finish the episode and stop collecting
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np

from eil import EilError
from eil.robots.loop import run_episode

MOVE_KEYS = {"w": 0, "s": 1, "a": 2, "d": 3, "r": 4, "f": 5}
CONTROL_KEYS = {"e", "p", "n", "x", "q"}
HELP = (
    "w/s front/back  a/d left/right  r/f up/down  e extraneous  p pause  n next  x discard  q quit"
)


class Discard(Exception):
    pass


def replay_keys(path: Path) -> Iterator[str]:
    """Keys from a file, checked whole before the first is used (before the arm moves):
    a file that is not UTF-8 text, or a token that is not a known key, is an error
    naming it."""
    try:
        text = Path(path).read_bytes().decode("utf-8")
    except OSError as err:
        raise EilError(f"--teleop replay {path}: {err.strerror}") from None
    except UnicodeDecodeError as err:
        raise EilError(f"{path}: not a text key file (byte {err.start} is not UTF-8)") from None
    tokens = text.split()
    for i, tok in enumerate(tokens):
        if tok not in MOVE_KEYS and tok not in CONTROL_KEYS:
            raise EilError(f"{path}: token {i} is {tok!r}, not a teleop key ({HELP})")
    return iter([*tokens, "q"])  # the file ran out: finish


def keyboard_keys() -> Iterator[str]:
    """Single key presses from the terminal (no Enter needed)."""
    import termios
    import tty

    if not sys.stdin.isatty():
        raise EilError("--teleop keyboard needs a terminal (use --teleop replay FILE otherwise)")
    fd = sys.stdin.fileno()
    saved = termios.tcgetattr(fd)
    print(HELP, file=sys.stderr)
    try:
        tty.setcbreak(fd)
        while True:
            key = sys.stdin.read(1).lower()
            if key == "\x03":
                raise KeyboardInterrupt
            if key in MOVE_KEYS or key in CONTROL_KEYS:
                yield key
    finally:
        termios.tcsetattr(fd, termios.TCSADRAIN, saved)


class TeleopPolicy:
    """The person as a policy for the shared control loop: returns the next move (with its
    extraneous label), or None when the episode is finished."""

    def __init__(self, keys: Iterator[str]):
        self.keys = keys
        self.marking = False
        self.quit = False

    def reset(self) -> None:
        self.marking = False

    def __call__(self, obs):
        paused = False
        for key in self.keys:
            if key == "p":
                paused = not paused
            elif paused:
                continue
            elif key == "e":
                self.marking = not self.marking
            elif key == "x":
                raise Discard
            elif key == "n":
                return None, {}
            elif key == "q":
                self.quit = True
                return None, {}
            else:
                return np.int64(MOVE_KEYS[key]), {"extraneous": self.marking}
        self.quit = True
        return None, {}


def collect_teleop(
    robot,
    keys: Iterator[str],
    out: Path,
    task: str,
    *,
    max_episodes: int = 100,
    max_steps: int = 500,
    force: bool = False,
    on_episode: Callable[[int], None] | None = None,
) -> int:
    """Record teleoperated episodes into ``out`` (atomically); returns how many were kept."""
    from eil.data.collect import episode_data
    from eil.data.dataset import DatasetWriter

    if robot.action_space.kind != "discrete":
        raise EilError("teleoperation uses the six discrete moves: the robot must be discrete")
    attrs = {
        "task": task,
        "robot": robot.name,
        "action_space": "discrete",
        "step_m": robot.action_space.step_m,
        "image_size": robot.image_size,
        "perfect": False,
        "teleop": True,
    }
    teleop = TeleopPolicy(keys)
    kept = 0
    with DatasetWriter(Path(out), attrs, force=force) as writer, robot:
        for index in range(max_episodes * 10):  # discarded attempts do not count
            if kept >= max_episodes or teleop.quit:
                break
            obs = robot.reset(seed=index)
            teleop.reset()
            scene = getattr(robot, "task", None) is not None  # sim, or the sim camera's scene
            objects = [robot.task_state().object_pos] if scene else []

            def track(step, objects=objects, scene=scene):
                if scene:
                    objects.append(robot.task_state().object_pos)

            try:
                log = run_episode(robot, teleop, obs, max_steps, on_step=track)
            except Discard:
                continue
            if len(log) == 0:
                continue
            metrics, obj = {}, None
            if scene:
                ee = np.stack([s.obs.ee_pos for s in log.steps] + [log.final_obs.ee_pos])
                obj = None if objects[0] is None else np.stack(objects)
                metrics = robot.task.metrics(ee.astype(np.float64), obj)
            attrs = {"episode": kept, "seed": index, **getattr(robot, "episode_attrs", {})}
            writer.add(episode_data(log, "discrete", metrics, attrs, obj))
            kept += 1
            if on_episode is not None:
                on_episode(kept)
        if kept == 0:
            raise EilError("no episode was kept; nothing written")
    return kept
