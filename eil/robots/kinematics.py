"""Pinocchio model of the Panda (example-robot-data's URDF): FK of the TCP and DLS IK.

The same URDF file is loaded by the PyBullet backend, so both backends share one kinematic
model. IK solves for a TCP position with the gripper pointing straight down (fixed yaw), with
the joint limits respected; a target it cannot reach raises ``IKError``.
"""

from __future__ import annotations

import sys
from functools import lru_cache
from pathlib import Path

import numpy as np

from eil import EilError

ARM_JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))
FINGER_JOINTS = ("panda_finger_joint1", "panda_finger_joint2")
TCP_FRAME = "panda_hand_tcp"
# SRDF "default" pose of example-robot-data's Panda.
DEFAULT_Q = np.array([0.0, -0.785398, 0.0, -2.35619, 0.0, 1.5707, 0.785398])
# Gripper pointing down: TCP z-axis along world -z, TCP x-axis along world +x.
R_DOWN = np.diag([1.0, -1.0, -1.0])


class IKError(EilError):
    """IK did not reach the target within tolerance; the command is not executed."""


class ModelNotFound(EilError):
    """example-robot-data's Panda model is not installed."""


def robots_share_dir() -> Path:
    """``.../cmeel.prefix/share`` holding ``example-robot-data/robots`` (package:// root)."""
    candidates = [Path(p) / "cmeel.prefix" / "share" for p in sys.path if p]
    candidates.append(Path(sys.prefix) / "share")
    for share in candidates:
        if (share / "example-robot-data" / "robots" / "panda_description").is_dir():
            return share
    raise ModelNotFound(
        "example-robot-data's Panda model was not found; install it with "
        "`pip install example-robot-data`"
    )


def panda_urdf() -> Path:
    """Path of the Panda URDF shipped by example-robot-data."""
    return robots_share_dir() / "example-robot-data/robots/panda_description/urdf/panda.urdf"


class PandaKinematics:
    """FK/IK of the 7 arm joints (fingers locked closed) with Pinocchio."""

    def __init__(self, urdf: Path | None = None, tcp_frame: str = TCP_FRAME):
        import pinocchio as pin

        self._pin = pin
        path = Path(urdf) if urdf is not None else panda_urdf()
        if not path.is_file():
            raise ModelNotFound(f"URDF not found: {path}")
        full = pin.buildModelFromUrdf(str(path))
        lock = [full.getJointId(j) for j in FINGER_JOINTS if full.existJointName(j)]
        q_ref = pin.neutral(full)
        self.model = pin.buildReducedModel(full, lock, q_ref) if lock else full
        if self.model.nq != 7:
            raise ModelNotFound(f"{path}: expected 7 arm joints, found {self.model.nq}")
        if not self.model.existFrame(tcp_frame):
            raise ModelNotFound(f"{path}: no frame named {tcp_frame!r}")
        self.data = self.model.createData()
        self.tcp_id = self.model.getFrameId(tcp_frame)
        self.lower = np.array(self.model.lowerPositionLimit, dtype=np.float64)
        self.upper = np.array(self.model.upperPositionLimit, dtype=np.float64)
        self.urdf = path

    def fk_pose(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """TCP position (3,) and rotation (3, 3) in the base frame."""
        pin = self._pin
        pin.framesForwardKinematics(self.model, self.data, np.asarray(q, dtype=np.float64))
        m = self.data.oMf[self.tcp_id]
        return np.array(m.translation), np.array(m.rotation)

    def fk(self, q: np.ndarray) -> np.ndarray:
        """TCP position (3,) in the base frame."""
        return self.fk_pose(q)[0]

    def ik(
        self,
        target: np.ndarray,
        q_seed: np.ndarray,
        rotation: np.ndarray = R_DOWN,
        tol_m: float = 1e-4,
        tol_rad: float = 1e-3,
        max_iters: int = 200,
        damping: float = 1e-2,
    ) -> np.ndarray:
        """Joint angles (7,) putting the TCP at ``target`` with orientation ``rotation``.

        Damped least squares on the 6-D pose error, projected onto the joint limits each
        iteration. Raises ``IKError`` when it does not converge to ``tol_m``/``tol_rad``.
        """
        pin = self._pin
        target = np.asarray(target, dtype=np.float64)
        if target.shape != (3,) or not np.all(np.isfinite(target)):
            raise IKError(f"IK target must be 3 finite numbers, got {target!r}")
        q = np.clip(np.asarray(q_seed, dtype=np.float64), self.lower, self.upper)
        err = np.zeros(6)
        lam2 = damping**2
        for _ in range(max_iters):
            pin.framesForwardKinematics(self.model, self.data, q)
            m = self.data.oMf[self.tcp_id]
            err[:3] = target - m.translation
            err[3:] = pin.log3(rotation @ m.rotation.T)
            if np.linalg.norm(err[:3]) < tol_m and np.linalg.norm(err[3:]) < tol_rad:
                return q
            jac = pin.computeFrameJacobian(
                self.model, self.data, q, self.tcp_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
            )
            dq = jac.T @ np.linalg.solve(jac @ jac.T + lam2 * np.eye(6), err)
            step = float(np.abs(dq).max())
            if step > 0.3:
                dq *= 0.3 / step
            q = np.clip(q + dq, self.lower, self.upper)
        raise IKError(
            f"IK did not converge for target {np.round(target, 4).tolist()} "
            f"(position error {np.linalg.norm(err[:3]) * 1000:.1f} mm, "
            f"orientation error {np.linalg.norm(err[3:]):.3f} rad)"
        )


@lru_cache(maxsize=1)
def default_kinematics() -> PandaKinematics:
    """A process-wide Pinocchio model (read-only use; each caller gets the same object)."""
    return PandaKinematics()
