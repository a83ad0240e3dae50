"""The one meaning of an action, shared by every backend (DESIGN section 3).

continuous: ``a`` in [-1, 1]^3, end-effector displacement ``a * step_m`` in the base frame.
discrete:   one of {front, back, left, right, up, down} = +-``step_m`` along base x, y, z.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from eil import EilError
from eil.choices import ActionKind

DISCRETE_MOVES: tuple[str, ...] = ("front", "back", "left", "right", "up", "down")
_MOVE_VECTORS = np.array(
    [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], dtype=np.float64
)
DEFAULT_STEP_M = 0.05


class ActionError(EilError):
    """An action that cannot be interpreted (wrong shape, NaN/inf, unknown move)."""


@dataclass(frozen=True)
class Spec:
    """Shape and dtype of one array; ``low``/``high`` bound it, ``n`` counts discrete values."""

    shape: tuple[int, ...]
    dtype: str
    low: float | None = None
    high: float | None = None
    n: int | None = None


@dataclass(frozen=True)
class ActionSpace:
    """Maps policy actions to Cartesian displacements and back (for scripted experts)."""

    kind: ActionKind = "continuous"
    step_m: float = DEFAULT_STEP_M

    def __post_init__(self) -> None:
        if self.kind not in ("continuous", "discrete"):
            raise ActionError(f"unknown action space {self.kind!r} (choose continuous or discrete)")
        if not (np.isfinite(self.step_m) and 0 < self.step_m <= 0.2):
            raise ActionError(f"step_m must be in (0, 0.2] m, got {self.step_m}")

    @property
    def spec(self) -> Spec:
        if self.kind == "continuous":
            return Spec(shape=(3,), dtype="float32", low=-1.0, high=1.0)
        return Spec(shape=(), dtype="int64", n=len(DISCRETE_MOVES))

    def to_displacement(self, action) -> np.ndarray:
        """Displacement (3,) in metres for ``action``; rejects NaN/inf and malformed input.

        Continuous components outside [-1, 1] are clipped (the max-step rule), never scaled up.
        """
        if self.kind == "discrete":
            index = move_index(action)
            return _MOVE_VECTORS[index] * self.step_m
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (3,):
            raise ActionError(f"continuous action must have shape (3,), got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ActionError(f"action contains NaN or inf: {a.tolist()}")
        return np.clip(a, -1.0, 1.0) * self.step_m

    def from_displacement(self, displacement: np.ndarray):
        """The action that best realises ``displacement`` (3,): clipped for continuous,
        the dominant axis for discrete (a zero displacement has no move). Used by scripted
        experts in both spaces."""
        d = np.asarray(displacement, dtype=np.float64)
        if self.kind == "continuous":
            return np.clip(d / self.step_m, -1.0, 1.0).astype(np.float32)
        if not np.any(d):  # argmax would say "front": the six moves have no "stay"
            raise ActionError("no discrete move realises a zero displacement (there is no stay)")
        axis = int(np.argmax(np.abs(d)))
        return np.int64(2 * axis + (0 if d[axis] >= 0 else 1))

    def sample(self, rng: np.random.Generator):
        """A uniformly random action (the random-policy baseline)."""
        if self.kind == "continuous":
            return rng.uniform(-1.0, 1.0, size=3).astype(np.float32)
        return np.int64(rng.integers(len(DISCRETE_MOVES)))


def move_index(action) -> int:
    """Index into DISCRETE_MOVES of a discrete action given as an int or a move name."""
    if isinstance(action, str):
        if action not in DISCRETE_MOVES:
            raise ActionError(f"unknown move {action!r} (choose from {', '.join(DISCRETE_MOVES)})")
        return DISCRETE_MOVES.index(action)
    a = np.asarray(action)
    if a.size != 1 or a.dtype.kind not in "iuf" or not float(a.reshape(())).is_integer():
        raise ActionError(f"discrete action must be an integer move index or name, got {action!r}")
    index = int(a.reshape(()))
    if not 0 <= index < len(DISCRETE_MOVES):
        raise ActionError(f"discrete action {index} out of range 0..{len(DISCRETE_MOVES) - 1}")
    return index
