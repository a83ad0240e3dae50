"""The one safety layer: sim and real refuse or clamp the same commands.

Every Cartesian command passes ``SafetyLimits.clamp_target`` before IK, and every joint target
passes ``SafetyLimits.check_joint_target`` before it reaches a backend.
"""

from __future__ import annotations

import numpy as np
from pydantic import BaseModel, ConfigDict, model_validator

from eil import EilError


class UnsafeCommand(EilError):
    """A command the safety layer refuses to send."""


class SafetyLimits(BaseModel):
    """Workspace box of the TCP (base frame, metres), max Cartesian step, max joint step."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    workspace_low: tuple[float, float, float] = (0.30, -0.28, 0.015)
    workspace_high: tuple[float, float, float] = (0.70, 0.28, 0.35)
    max_step_m: float = 0.05
    max_joint_step_rad: float = 0.6
    joint_margin_rad: float = 0.0

    @model_validator(mode="after")
    def _check(self) -> SafetyLimits:
        low, high = np.array(self.workspace_low), np.array(self.workspace_high)
        if not np.all(np.isfinite(low)) or not np.all(np.isfinite(high)) or np.any(low >= high):
            raise ValueError(f"workspace_low {self.workspace_low} must be below workspace_high")
        if not 0 < self.max_step_m <= 0.2:
            raise ValueError(f"max_step_m must be in (0, 0.2], got {self.max_step_m}")
        return self

    def contains(self, pos: np.ndarray, tol: float = 1e-9) -> bool:
        p = np.asarray(pos)
        return bool(
            np.all(p >= np.array(self.workspace_low) - tol)
            and np.all(p <= np.array(self.workspace_high) + tol)
        )

    def clamp_target(self, current: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, bool]:
        """Limit ``target`` to ``max_step_m`` from ``current`` and to the workspace box.

        Returns the safe target and whether anything was clamped. NaN/inf is refused.
        """
        current = np.asarray(current, dtype=np.float64)
        target = np.asarray(target, dtype=np.float64)
        if not (np.all(np.isfinite(current)) and np.all(np.isfinite(target))):
            raise UnsafeCommand(f"non-finite Cartesian target {target.tolist()}")
        step = target - current
        norm = float(np.linalg.norm(step))
        safe = target
        if norm > self.max_step_m:
            safe = current + step * (self.max_step_m / norm)
        safe = np.clip(safe, self.workspace_low, self.workspace_high)
        return safe, bool(not np.allclose(safe, target, atol=1e-12))

    def check_joint_target(
        self, q_current: np.ndarray, q_target: np.ndarray, lower: np.ndarray, upper: np.ndarray
    ) -> None:
        """Refuse joint targets that are non-finite, outside limits, or jump too far."""
        q_target = np.asarray(q_target, dtype=np.float64)
        if not np.all(np.isfinite(q_target)):
            raise UnsafeCommand(f"non-finite joint target {q_target.tolist()}")
        m = self.joint_margin_rad
        bad = np.flatnonzero((q_target < lower + m - 1e-9) | (q_target > upper - m + 1e-9))
        if bad.size:
            j = int(bad[0])
            raise UnsafeCommand(
                f"joint {j + 1} target {q_target[j]:.4f} rad outside [{lower[j] + m:.4f}, "
                f"{upper[j] - m:.4f}]"
            )
        jump = np.abs(q_target - np.asarray(q_current))
        if float(jump.max()) > self.max_joint_step_rad:
            j = int(np.argmax(jump))
            raise UnsafeCommand(
                f"joint {j + 1} would move {jump[j]:.3f} rad in one step "
                f"(limit {self.max_joint_step_rad} rad)"
            )
