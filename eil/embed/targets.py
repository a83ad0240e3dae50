"""Self-supervised auxiliary targets for encoder training (``EmbedTrainConfig.aux``).

Each is computed from one demo's recorded gripper positions (``ee_pos``, the first three
state entries), never from labels or the simulator's privileged state, and gives, for the
sampled frames ``idx``, a ``(len(idx), width)`` target. Lengths are in units of 0.1 m, so
targets are of order one.

- ``progress`` (1): frame index over demo length.
- ``hindsight`` (3): the displacement still to go to where the demo ends,
  ``ee[T-1] - ee[t]``.
- ``hindsight-next`` (3): the same from where this frame's action leads,
  ``ee[T-1] - ee[t+1]``, so the action, not only the picture, decides it.
- ``remaining`` (1): the hindsight displacement's length over its largest in the demo (the
  fraction of the way still to go; it rises while a demo goes astray).
- ``contact`` (5): for tasks that act on an object at the table (Push). The gripper's
  progress is the object's, and proprioception sees that only while the gripper is at the
  table (below ``contact_height_m``):
  the displacement from where this frame's action leads to where the gripper first reaches
  the table (3; zero from then on), the fraction of its travel at the table still to come
  (1; one before it gets there, zero once it is done), and its height (1).
"""

from __future__ import annotations

from collections.abc import Callable

import torch

from eil.choices import AuxName

# the names of the targets below, for configs (a test keeps them equal to TARGETS' keys)
TargetName = AuxName

UNIT_M = 0.1


def _later(positions: torch.Tensor, idx: torch.Tensor, ahead: int) -> torch.Tensor:
    return positions[(idx + ahead).clamp(max=len(positions) - 1)]


def progress(positions: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    return (idx.float() / len(positions))[:, None]


def hindsight(positions: torch.Tensor, idx: torch.Tensor, ahead: int = 0) -> torch.Tensor:
    """The displacement to the last position from frames ``idx + ahead`` (clamped)."""
    return (positions[-1] - _later(positions, idx, ahead)) / UNIT_M


def remaining(positions: torch.Tensor) -> torch.Tensor:
    """(T,) distance to the last position over the largest such."""
    d = (positions[-1] - positions).norm(dim=-1)
    return d / d.max().clamp_min(1e-6)


def contact(positions: torch.Tensor, idx: torch.Tensor, height_m: float) -> torch.Tensor:
    """(len(idx), 5): approach displacement, table travel still to come, height."""
    low = positions[:, 2] < height_m
    first = int(low.float().argmax()) if bool(low.any()) else len(positions) - 1
    approach = (positions[first] - _later(positions, idx, 1)) / UNIT_M
    approach[idx >= first] = 0.0
    step = (positions[1:, :2] - positions[:-1, :2]).norm(dim=-1) * low[:-1]
    travelled = torch.cat([step.new_zeros(1), step.cumsum(0)])
    total = float(travelled[-1])  # 0: never at the table, none of that travel is done
    to_come = 1.0 - travelled / total if total > 0 else torch.ones_like(travelled)
    height = positions[:, 2] / UNIT_M
    return torch.cat([approach, to_come[idx, None], height[idx, None]], dim=1)


# name -> (what each of its numbers is, target(positions, idx, contact_height_m))
TARGETS: dict[
    str, tuple[tuple[str, ...], Callable[[torch.Tensor, torch.Tensor, float], torch.Tensor]]
] = {
    "progress": (("progress",), lambda p, i, h: progress(p, i)),
    "hindsight": (("to go x", "to go y", "to go z"), lambda p, i, h: hindsight(p, i, 0)),
    "hindsight-next": (("to go x", "to go y", "to go z"), lambda p, i, h: hindsight(p, i, 1)),
    "remaining": (("fraction to go",), lambda p, i, h: remaining(p)[i, None]),
    "contact": (
        ("approach x", "approach y", "approach z", "table travel to come", "height"),
        contact,
    ),
}


def target_width(name: str) -> int:
    return len(TARGETS[name][0])


def target_parts(name: str) -> tuple[str, ...]:
    return TARGETS[name][0]


def aux_target(
    name: str, positions: torch.Tensor, idx: torch.Tensor, contact_height_m: float
) -> torch.Tensor:
    return TARGETS[name][1](positions, idx, contact_height_m)
