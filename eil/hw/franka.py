"""The real Franka arm through franky (libfranka), with a camera: the same ``Robot`` contract
as the sim, so the same policy, control loop and safety layer drive it. Its task is its
camera's (``Camera.task``: the sim mirror's scene, None for a real camera).

Safety, on top of what ``Robot.act`` already does (action -> workspace/step clamp -> IK ->
joint-limit and joint-step checks):

- Before every motion, the Pinocchio FK of the measured joints must agree with the pose the
  robot reports within ``fk_tolerance_m``; otherwise nothing moves (wrong model, wrong
  flange/TCP offset, a robot that is not where we think). franky-sim models an FR3 and
  example-robot-data is the Panda: their TCPs differ by ~1 mm over the workspace (measured),
  and ``tcp_offset_m`` corrects a known constant offset in config rather than loosening the
  check.
- Motions run at ``dynamics_factor`` of the arm's limits (default 0.1).
- A reflex or control error is recovered (``recover_from_errors``) and the motion retried at
  most ``max_retries`` times, then the robot stops with a clear message.
- ``close()`` (also on Ctrl-C, through the context manager) stops any motion and
  disconnects. Every command sent is appended to ``sent`` (and to ``command_log`` if set).

Deadlines, so that nothing waits on the arm for ever and Ctrl-C / SIGTERM act within a
second: TCP connect (``connect_timeout_s``); the libfranka handshake, probed in Python before
franky is given the host (libfranka itself waits for ever on a host that accepts TCP and
never answers; ``handshake_timeout_s``); franky's own connect, run off the main thread
(``franky_connect_timeout_s``); every motion, started asynchronously and joined in short
slices, bounded by ``motion_deadline_s`` (then the arm is stopped); error recovery and stop.
State reads are bounded by libfranka's own 1 s UDP timeout. The probes and deadlines are in
``libfranka.py``.
"""

from __future__ import annotations

import contextlib
import json
import time
from pathlib import Path

import numpy as np

from eil import EilError
from eil.hw.libfranka import (
    FrankaError,
    call_with_deadline,
    check_handshake,
    motion_deadline_s,
)
from eil.robots.actions import ActionSpace
from eil.robots.base import Observation, Robot
from eil.robots.camera import Camera, CameraError
from eil.robots.kinematics import DEFAULT_Q
from eil.robots.safety import SafetyLimits

HOME_TCP = (0.45, 0.0, 0.18)  # the sim's home: the same start pose on both backends
POLL_S = 0.01  # how often a running motion is polled (Python sleeps between polls)
CALL_TIMEOUT_S = 5.0  # error recovery, stop: request-reply exchanges with the controller
# an arm is still when its measured joints move slower than still_rad_s over this window
# (positions, not the reported velocities: franky-sim reports 0.077 rad/s on joint 7 of an
# arm at rest, whose position drifts 1.5e-4 rad/s; measured, franky-sim 2.0 with mujoco)
SETTLE_WINDOW_S = 0.03


def joint_speed(q_before: np.ndarray, q_after: np.ndarray, dt_s: float) -> float:
    """The fastest joint's speed (rad/s) between two measured joint positions ``dt_s``
    apart."""
    if dt_s <= 0:
        raise ValueError(f"dt_s must be positive, got {dt_s}")
    return float(np.abs(np.asarray(q_after) - np.asarray(q_before)).max() / dt_s)


class FrankaRobot(Robot):
    name = "franka"

    def __init__(
        self,
        host: str = "172.16.0.2",
        camera: Camera | None = None,
        action_space: ActionSpace | None = None,
        safety: SafetyLimits | None = None,
        image_size: int = 84,
        dynamics_factor: float = 0.1,
        fk_tolerance_m: float = 0.005,
        tcp_offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0),
        max_retries: int = 2,
        settle_s: float = 1.0,
        still_rad_s: float = 0.01,
        command_log: Path | None = None,
        dry_run: bool = False,
        connect_timeout_s: float = 3.0,
        handshake_timeout_s: float = 5.0,
        franky_connect_timeout_s: float = 10.0,
        motion_slack: float = 3.0,
    ):
        super().__init__(
            action_space, safety, image_size, task=None if camera is None else camera.task
        )
        if not 0 < dynamics_factor <= 1:
            raise EilError(f"dynamics_factor must be in (0, 1], got {dynamics_factor}")
        deadlines = {
            "connect_timeout_s": connect_timeout_s,
            "handshake_timeout_s": handshake_timeout_s,
            "franky_connect_timeout_s": franky_connect_timeout_s,
        }
        for name, value in deadlines.items():
            if not 0 < value <= 60:
                raise EilError(f"{name} must be in (0, 60] s, got {value}")
        if not 1 <= motion_slack <= 100:
            raise EilError(f"motion_slack must be in [1, 100], got {motion_slack}")
        if camera is not None and camera.image_size != self.image_size:
            raise EilError(
                f"camera gives {camera.image_size} px images, the robot is set up for "
                f"{self.image_size} px"
            )
        self.host, self.camera = host, camera
        self.dynamics_factor = dynamics_factor
        self.fk_tolerance_m = fk_tolerance_m
        self.tcp_offset = np.asarray(tcp_offset_m, dtype=np.float64)
        self.max_retries, self.settle_s, self.still_rad_s = max_retries, settle_s, still_rad_s
        self.command_log = Path(command_log) if command_log else None
        self.dry_run = dry_run  # Robot.act then never calls _execute; homing is skipped too
        self.connect_timeout_s, self.handshake_timeout_s = connect_timeout_s, handshake_timeout_s
        self.franky_connect_timeout_s, self.motion_slack = franky_connect_timeout_s, motion_slack
        self.home_q = self.kinematics.ik(np.array(HOME_TCP), DEFAULT_Q)
        self.sent: list[dict] = []
        self.arm = None
        self._t0 = time.monotonic()
        self._last_ee: tuple[float, np.ndarray] | None = None

    # ---- lifecycle ---------------------------------------------------------------------
    def _connect(self) -> None:
        import franky

        check_handshake(self.host, self.connect_timeout_s, self.handshake_timeout_s)
        try:  # off the main thread: libfranka's blocking connect would hold off Ctrl-C
            self.arm = call_with_deadline(
                lambda: franky.Robot(self.host, realtime_config=franky.RealtimeConfig.Ignore),
                self.franky_connect_timeout_s,
                "franky-connect",
                release=lambda arm: arm.stop(),  # a connection that came too late: drop it
            )
        except TimeoutError:
            raise FrankaError(
                f"the Franka at {self.host} answered the handshake, but libfranka did not "
                f"finish connecting within {self.franky_connect_timeout_s:g} s"
            ) from None
        except Exception as err:  # libfranka: incompatible version, network, busy
            raise FrankaError(f"cannot connect to the Franka at {self.host}: {err}") from None
        self.arm.relative_dynamics_factor = self.dynamics_factor
        if self.camera is not None:
            self.camera.start()

    def _close(self) -> None:
        if self.arm is not None:
            self._stop_motion()
            self.arm = None
        if self.camera is not None:
            self.camera.stop()

    def _reset(self, seed: int | None = None) -> None:
        """Home the arm (a joint motion to the same start pose as the sim)."""
        if self.camera is not None:
            self.camera.reset(seed)
        self._check_model()
        self._move(self.home_q, kind="home")
        self._t0 = time.monotonic()
        self._last_ee = None

    # ---- sensing -----------------------------------------------------------------------
    def _call(self, what: str, fn):
        try:
            return fn()
        except Exception as err:  # a dead connection surfaces as a franky/libfranka error
            raise FrankaError(
                f"lost the Franka at {self.host} while reading {what}: {err}"
            ) from None

    def _measured_joints(self) -> np.ndarray:
        return np.array(self._call("joints", lambda: self.arm.current_joint_state.position))

    def reported_tcp(self) -> np.ndarray:
        """The TCP position the robot itself reports (its O_T_EE)."""
        return np.array(self._state().O_T_EE.translation, dtype=np.float64)

    def model_tcp(self, q: np.ndarray) -> np.ndarray:
        pos, rot = self.kinematics.fk_pose(q)
        return pos + rot @ self.tcp_offset

    def _state(self):
        return self._call("the robot state", lambda: self.arm.state)

    def _check_model(self) -> np.ndarray:
        """Refuse to move when our FK and the robot's own pose disagree (both from one
        state snapshot, so a moving arm cannot fake a mismatch)."""
        st = self._state()
        q = np.array(st.q, dtype=np.float64)
        ours, theirs = self.model_tcp(q), np.array(st.O_T_EE.translation, dtype=np.float64)
        err = float(np.linalg.norm(ours - theirs))
        if err > self.fk_tolerance_m:
            raise FrankaError(
                f"model check failed: Pinocchio FK puts the TCP at {np.round(ours, 4).tolist()}, "
                f"the robot reports {np.round(theirs, 4).tolist()} ({1000 * err:.1f} mm apart, "
                f"tolerance {1000 * self.fk_tolerance_m:.1f} mm). Check the end-effector "
                "(flange/TCP) setting in Desk and tcp_offset_m; not moving."
            )
        return q

    def _observe(self) -> Observation:
        q = self._measured_joints()
        ee = self.model_tcp(q)
        now = time.monotonic()
        vel = np.zeros(3)
        if self._last_ee is not None and now > self._last_ee[0]:
            vel = (ee - self._last_ee[1]) / (now - self._last_ee[0])
        self._last_ee = (now, ee)
        if self.camera is None:
            raise EilError("the Franka backend needs a camera for observations")
        try:
            rgb = self.camera.read(q)
        except CameraError as err:
            self._stop_motion()
            raise FrankaError(f"camera failed, arm stopped: {err}") from None
        return Observation(
            rgb=rgb,
            ee_pos=ee.astype(np.float32),
            ee_vel=vel.astype(np.float32),
            joint_pos=q.astype(np.float32),
            timestamp=now - self._t0,
        )

    # ---- actuation ---------------------------------------------------------------------
    def _stop_motion(self) -> None:
        """Stop the arm, bounded (already stopped, or the connection gone: nothing to do)."""
        if self.arm is not None:
            with contextlib.suppress(Exception):
                call_with_deadline(self.arm.stop, CALL_TIMEOUT_S, "franky-stop")

    def _record(self, entry: dict) -> None:
        self.sent.append(entry)
        if self.command_log is not None:
            with open(self.command_log, "a") as f:
                f.write(json.dumps(entry) + "\n")

    def _move(self, q_target: np.ndarray, kind: str = "step") -> dict:
        import franky

        entry = {"kind": kind, "q": np.round(q_target, 6).tolist(), "t": time.time()}
        if self.dry_run:
            self._record({**entry, "dry_run": True})
            return {"dry_run": True}
        for attempt in range(self.max_retries + 1):
            self._record({**entry, "attempt": attempt})
            try:
                self._run_motion(franky.JointMotion(q_target.tolist()), q_target)
                break
            except franky.ControlException as err:
                if attempt == self.max_retries:
                    self._stop_motion()
                    raise FrankaError(
                        f"motion failed {attempt + 1} times ({err}); stopped. Clear the "
                        "cause (contact, limits) and recover in Desk before retrying."
                    ) from None
                self._recover()
            except FrankaError:
                raise
            except Exception as err:
                self._stop_motion()
                raise FrankaError(
                    f"lost the Franka at {self.host} during a motion: {err}"
                ) from None
        self._settle()
        return {"attempts": attempt + 1}

    def _run_motion(self, motion, q_target: np.ndarray) -> None:
        """Start ``motion`` asynchronously and poll it, sleeping in Python between polls,
        within ``motion_deadline_s``; past it the arm is stopped.

        Not franky's ``join_motion(timeout)``: a Ctrl-C that lands while it waits becomes a
        stopped motion ("Move command preempted", a ControlException that looks like a reflex
        and would be retried) and the KeyboardInterrupt is lost (measured, franky 2.0 on
        franky-sim). Here a signal lands in ``time.sleep`` and stops the arm (``close``)."""
        q_now = self._measured_joints()
        limit = motion_deadline_s(q_now, q_target, self.dynamics_factor, self.motion_slack)
        deadline = time.monotonic() + limit
        try:
            self.arm.move(motion, asynchronous=True)
            while not self.arm.poll_motion():  # True once finished; raises its errors
                time.sleep(POLL_S)
                if time.monotonic() > deadline:
                    self._stop_motion()
                    self._measured_joints()  # a controller that died says so here
                    far = float(np.abs(q_target - q_now).max())
                    raise FrankaError(
                        f"motion did not finish within {limit:.1f} s (the bound for "
                        f"{far:.3f} rad at dynamics factor {self.dynamics_factor:g}); arm "
                        "stopped"
                    )
        except BaseException as err:  # Ctrl-C, SIGTERM or an error: never leave it moving
            if not isinstance(err, FrankaError):
                self._stop_motion()
            raise

    def _recover(self) -> None:
        try:
            call_with_deadline(self.arm.recover_from_errors, CALL_TIMEOUT_S, "franky-recover")
        except TimeoutError:
            raise FrankaError(
                f"the Franka at {self.host} did not answer the error recovery within "
                f"{CALL_TIMEOUT_S:g} s"
            ) from None
        except Exception as err:
            raise FrankaError(
                f"lost the Franka at {self.host} while reading the error state: {err}"
            ) from None

    def _settle(self) -> None:
        """Wait (at most ``settle_s``) until the joints are still, so that the next
        observation shows where the motion ended."""
        deadline = time.monotonic() + self.settle_s
        q_before, t_before = np.array(self._state().q), time.monotonic()
        while time.monotonic() < deadline:
            time.sleep(SETTLE_WINDOW_S)
            q, t = np.array(self._state().q), time.monotonic()
            if joint_speed(q_before, q, t - t_before) < self.still_rad_s:
                return
            q_before, t_before = q, t

    def _execute(self, q_target: np.ndarray) -> dict:
        self._check_model()
        return self._move(q_target)
