"""Teleoperation input (paper 4.2): a person drives the arm with the six discrete moves from
the keyboard, optionally marking extraneous stretches, as a policy for the shared control
loop. Recording the episodes is ``eil/stages/teleop.py``.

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
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from eil import EilError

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

    def __init__(self, keys: Iterator[str], perfect: bool = False):
        self.keys = keys
        self.perfect = perfect  # the person says these demos hold no extraneous stretch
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
