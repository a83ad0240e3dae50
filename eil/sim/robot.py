"""PyBullet Panda backend: one DIRECT BulletClient per instance, no global state. The robot
is given its task scene (a ``SimTask`` of ``tasks.py``, or a task config or name that
``make_task`` turns into one), builds it in its simulator and places it at every reset."""

from __future__ import annotations

import numpy as np

from eil.sim.quiet import quiet_stdout

with quiet_stdout():
    import pybullet as p
    from pybullet_utils.bullet_client import BulletClient

from eil import EilError
from eil.config import CameraConfig, TaskConfig
from eil.robots.actions import ActionSpace
from eil.robots.base import Observation, Robot
from eil.robots.kinematics import ARM_JOINTS, DEFAULT_Q, FINGER_JOINTS, TCP_FRAME
from eil.robots.safety import SafetyLimits
from eil.sim.camera import Camera
from eil.sim.tasks import SimTask, make_task
from eil.sim.urdf import bullet_urdf

HOME_TCP = (0.45, 0.0, 0.18)
ARM_FORCES = (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0)
# the sim camera drives its arm to the real arm's joints in at most this many control
# periods (a move of the arm runs to its end before the next frame; the sim's own arm
# covers about 60 % of a move a period, so ten leave well under a millimetre)
MIRROR_PERIODS = 10
MIRROR_TOLERANCE_RAD = 1e-3


TABLE_HALF_EXTENTS = (0.45, 0.5, 0.02)
TABLE_CENTRE = (0.4, 0.0, -0.02)  # top surface at z = 0, the robot base on it
TABLE_RGBA = (0.6, 0.5, 0.4, 1.0)


def add_table(client) -> int:
    col = client.createCollisionShape(p.GEOM_BOX, halfExtents=TABLE_HALF_EXTENTS)
    vis = client.createVisualShape(p.GEOM_BOX, halfExtents=TABLE_HALF_EXTENTS, rgbaColor=TABLE_RGBA)
    table = client.createMultiBody(0, col, vis, TABLE_CENTRE)
    client.changeDynamics(table, -1, lateralFriction=0.5)
    return table


class SimRobot(Robot):
    """Simulated Panda on a table with a task scene and a fixed camera.

    ``render="fast"`` (default) draws collision geometry (~1 ms a frame at 84 px);
    ``render="visual"`` draws the original meshes (~30 ms a frame). ``task``: the scene, a
    ``SimTask`` (it then serves this robot alone: the robot builds it in its simulator) or a
    task config or name.
    """

    name = "sim"
    task: SimTask

    def __init__(
        self,
        task: SimTask | TaskConfig | str = "reach",
        action_space: ActionSpace | None = None,
        image_size: int = 84,
        render: str = "fast",
        camera: CameraConfig | None = None,
        safety: SafetyLimits | None = None,
        physics_dt: float = 1 / 500,
        substeps: int = 20,
        home_tcp: tuple[float, float, float] = HOME_TCP,
    ):
        if render not in ("fast", "visual"):
            raise EilError(f"render must be 'fast' or 'visual', got {render!r}")
        sim_task = task if isinstance(task, SimTask) else make_task(task)
        self.task_config = sim_task.config
        if action_space is None:
            kind = "continuous"
            action_space = ActionSpace(kind, self.task_config.step_m[kind])
        super().__init__(action_space, safety, image_size, task=sim_task)
        self.render_mode = render
        self.camera_config = camera or self.task_config.camera
        self.physics_dt = physics_dt
        self.substeps = substeps
        self.control_dt = physics_dt * substeps
        self.home_q = self.kinematics.ik(np.array(home_tcp), DEFAULT_Q)
        self.client: BulletClient | None = None
        self._background: np.ndarray | None = None

    # ---- lifecycle ---------------------------------------------------------------------
    def _connect(self) -> None:
        with quiet_stdout():
            c = BulletClient(connection_mode=p.DIRECT)
        self.client = c
        c.setTimeStep(self.physics_dt)
        c.setGravity(0, 0, -9.81)
        self.table = add_table(c)
        # No self-collision: joint limits and gripper-down IK keep the links apart inside
        # the workspace box, and self-collision checks cost 40 % of a control step.
        self.panda = c.loadURDF(
            str(bullet_urdf(self.render_mode == "fast")),
            [0, 0, 0],
            [0, 0, 0, 1],
            useFixedBase=True,
        )
        infos = [c.getJointInfo(self.panda, j) for j in range(c.getNumJoints(self.panda))]
        names = {info[1].decode(): j for j, info in enumerate(infos)}
        links = {info[12].decode(): j for j, info in enumerate(infos)}
        self.arm_ids = [names[n] for n in ARM_JOINTS]
        self.finger_ids = [names[n] for n in FINGER_JOINTS]
        self.tcp_link = links[TCP_FRAME]
        if self.render_mode == "fast":
            for link in range(-1, c.getNumJoints(self.panda)):
                shade = 0.25 if link >= self.arm_ids[-1] else 0.9
                c.changeVisualShape(self.panda, link, rgbaColor=[shade, shade, shade, 1])
        self.task.build(c)
        background = None
        if self.render_mode == "fast":  # draw the table once, not every frame
            background = self._table_image()
            c.changeVisualShape(self.table, -1, rgbaColor=[0, 0, 0, 0])
        self.camera = Camera(c, self.image_size, self.camera_config, background)
        self._set_joints(self.home_q)
        self._fresh = True

    def _table_image(self) -> np.ndarray:
        """The table alone, from the task camera (rendered once per simulator build)."""
        if self._background is None:
            with quiet_stdout():
                solo = BulletClient(connection_mode=p.DIRECT)
            try:
                add_table(solo)
                self._background, _ = Camera(solo, self.image_size, self.camera_config)._render()
            finally:
                solo.disconnect()
        return self._background

    def _close(self) -> None:
        if self.client is not None:
            self.client.disconnect()
            self.client = None

    def _set_joints(self, q: np.ndarray) -> None:
        c = self.client
        for j, v in zip(self.arm_ids, q, strict=True):
            c.resetJointState(self.panda, j, float(v), 0.0)
        for j in self.finger_ids:
            c.resetJointState(self.panda, j, 0.0, 0.0)

    def _reset(self, seed: int | None = None) -> None:
        """Rebuild the world unless it is fresh, place the task, home the arm.

        PyBullet's saveState/restoreState leaves solver warm-start state behind (episodes
        then differ by 1e-6 rad after two steps and diverge), so an episode always starts in
        a new simulator (~15 ms): its content depends on its seed alone.
        """
        if not self._fresh:
            self._close()
            self._connect()
        self._fresh = False
        rng = np.random.default_rng(seed)
        self.task.reset(rng)
        self._set_joints(self.home_q)
        self._hold(self.home_q)
        self._hold_fingers()
        self._steps = 0
        self._ee = self.kinematics.fk(self.home_q)
        self._ee_vel = np.zeros(3)

    # ---- sensing -----------------------------------------------------------------------
    def _measured_joints(self) -> np.ndarray:
        states = self.client.getJointStates(self.panda, self.arm_ids)
        return np.array([s[0] for s in states], dtype=np.float64)

    def _observe(self) -> Observation:
        q = self._measured_joints()
        return Observation(
            rgb=self.camera.render(),
            ee_pos=self._ee.astype(np.float32),
            ee_vel=self._ee_vel.astype(np.float32),
            joint_pos=q.astype(np.float32),
            timestamp=self._steps * self.control_dt,
        )

    def mirror(self, q: np.ndarray) -> None:
        """Show the arm at joints ``q`` (the sim camera of the real arm). A scene with an
        object the arm moves (Push's cube) sees the arm driven there through the physics,
        one control period after another (``MIRROR_PERIODS`` at most), so that it pushes
        what it meets as the real arm would; any other scene sees it set there."""
        self._require()
        q = np.asarray(q, dtype=np.float64)
        if self.task.moves_objects:
            for _ in range(MIRROR_PERIODS):
                if np.abs(self._measured_joints() - q).max() < MIRROR_TOLERANCE_RAD:
                    break
                self._execute(q)
        self._set_joints(q)

    def render(self) -> np.ndarray:
        self._require()
        return self.camera.render()

    def tcp_pose_bullet(self) -> np.ndarray:
        """PyBullet's own TCP link frame position (for cross-checking Pinocchio FK)."""
        return np.array(
            self.client.getLinkState(self.panda, self.tcp_link, computeForwardKinematics=True)[4]
        )

    @property
    def camera_view(self) -> dict:
        return self.camera_config.model_dump(mode="json")

    # ---- actuation ---------------------------------------------------------------------
    def _hold(self, q_target: np.ndarray) -> None:
        """Position targets for the arm (the fingers stay closed, set in ``_hold_fingers``)."""
        self.client.setJointMotorControlArray(
            self.panda,
            self.arm_ids,
            p.POSITION_CONTROL,
            targetPositions=q_target.tolist(),
            forces=ARM_FORCES,
        )

    def _hold_fingers(self) -> None:
        self.client.setJointMotorControlArray(
            self.panda,
            self.finger_ids,
            p.POSITION_CONTROL,
            targetPositions=[0.0, 0.0],
            forces=[20.0, 20.0],
        )

    def _execute(self, q_target: np.ndarray) -> dict:
        """Track a straight joint-space ramp to ``q_target`` over one control period.

        Like a real arm's motion generator (and unlike a step change of the position target,
        which makes the arm jerk at 25 Hz and kick objects it touches).
        """
        q_start = self._measured_joints()
        for k in range(1, self.substeps + 1):
            self._hold(q_start + (q_target - q_start) * (k / self.substeps))
            self.client.stepSimulation()
        self._steps += 1
        ee = self.kinematics.fk(self._measured_joints())
        self._ee_vel = (ee - self._ee) / self.control_dt
        self._ee = ee
        return {}
