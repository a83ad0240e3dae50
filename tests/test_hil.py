"""Hardware-in-the-loop: the Franka backend's real code path against franky-sim (the
libfranka protocol on a 127.x address, started and stopped here), and the same deploy loop
and fault cases on the sim backend. Every command that reaches the arm is recorded and
checked."""

import json
import random
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from cli_runner import run_eil

from eil import EilError
from eil.data.dataset import Dataset
from eil.hw import FrankaRobot
from eil.hw.camera import RealSenseCamera
from eil.hw.franka import HOME_TCP, FrankaError
from eil.policy.agent import RandomAgent, check_fits
from eil.policy.train import mirror_refusal
from eil.robots.actions import DISCRETE_MOVES, ActionError, ActionSpace
from eil.robots.camera import Camera, CameraError
from eil.robots.safety import SafetyLimits
from eil.robots.task import Task
from eil.sim import SimRobot
from eil.sim.mirror import SimCamera

pytestmark = pytest.mark.hil

FRANKY_SIM = shutil.which("franky-sim") or str(Path(sys.executable).parent / "franky-sim")


def _listening(host: str, port: int = 1337) -> bool:
    try:
        with socket.create_connection((host, port), timeout=0.2):
            return True
    except OSError:
        return False


class FrankySim:
    """A franky-sim server on its own loopback address."""

    def __init__(self):
        # a loopback address nothing listens on (another test's server may still run)
        self.host = next(
            h
            for h in (f"127.0.0.{random.randint(2, 250)}" for _ in range(100))
            if not _listening(h)
        )
        self.proc = subprocess.Popen(
            [FRANKY_SIM, "-s", "mujoco", "--hostname", self.host],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        # ready = libfranka can connect (the TCP listener is up well before the simulation
        # answers, the more so on a loaded machine); franky is the hw extra's, so imported
        # only once a test that needs it has not been skipped
        import franky

        deadline = time.monotonic() + 90
        while True:
            if self.proc.poll() is not None or time.monotonic() > deadline:
                self.stop()
                pytest.fail(f"franky-sim did not become ready on {self.host}")
            if _listening(self.host):
                try:
                    franky.Robot(self.host, realtime_config=franky.RealtimeConfig.Ignore)
                    break
                except Exception:
                    pass
            time.sleep(0.5)

    def stop(self):
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(10)


@pytest.fixture(scope="module")
def server():
    pytest.importorskip("franky")
    if not Path(FRANKY_SIM).exists():
        pytest.skip("franky-sim is not installed")
    sim = FrankySim()
    yield sim
    sim.stop()


def _franka(host, **kw):
    kw.setdefault("camera", SimCamera("reach", 32))
    kw.setdefault("image_size", 32)
    return FrankaRobot(host=host, dynamics_factor=0.3, **kw)


def test_homing_and_model_check(server):
    with _franka(server.host) as robot:
        obs = robot.reset(seed=0)
        assert np.linalg.norm(obs.ee_pos - np.array(HOME_TCP)) < 0.002
        # FR3 (franky-sim) vs Panda (our URDF): the measured FK difference is small
        diff = np.linalg.norm(robot.model_tcp(robot._measured_joints()) - robot.reported_tcp())
        assert diff < 0.002
        assert obs.rgb.shape == (32, 32, 3)


def test_each_discrete_move_lands_on_its_ik_target(server):
    space = ActionSpace("discrete", 0.02)
    with _franka(server.host, action_space=space) as robot:
        robot.reset(seed=0)
        for move in range(len(DISCRETE_MOVES)):
            applied = robot.act(np.int64(move))
            reached = robot.model_tcp(robot._measured_joints())
            err = np.linalg.norm(reached - applied.target_pos)
            assert err < 0.002, (DISCRETE_MOVES[move], err)
            sent = np.array(robot.sent[-1]["q"])
            np.testing.assert_allclose(sent, applied.joint_target, atol=1e-5)


def test_outside_workspace_is_clamped_never_sent(server):
    limits = SafetyLimits()
    with _franka(server.host, action_space=ActionSpace("continuous", 0.05)) as robot:
        robot.reset(seed=0)
        for _ in range(6):  # keep pushing down: the floor of the box holds
            applied = robot.act(np.array([0.0, 0.0, -1.0], np.float32))
        assert applied.clamped
        for entry in robot.sent:
            tcp = robot.kinematics.fk(np.array(entry["q"]))
            assert np.all(tcp >= np.array(limits.workspace_low) - 1e-4)
            assert np.all(tcp <= np.array(limits.workspace_high) + 1e-4)


def test_nan_action_is_refused_and_nothing_sent(server):
    with _franka(server.host) as robot:
        robot.reset(seed=0)
        n = len(robot.sent)
        with pytest.raises(ActionError, match="NaN"):
            robot.act(np.array([np.nan, 0.0, 0.0]))
        assert len(robot.sent) == n


def test_camera_timeout_stops_the_arm(server):
    class DeadCamera(Camera):
        def start(self):
            pass

        def read(self, joints=None):
            raise CameraError("no camera frame within 1.0 s")

        def stop(self):
            pass

    robot = _franka(server.host, camera=DeadCamera(32))
    with robot, pytest.raises(FrankaError, match="camera failed, arm stopped"):
        robot.reset(seed=0)


def test_the_task_scene_comes_through_the_camera_interface():
    """The Franka's task is its camera's, through the declared ``Task`` interface: the sim
    mirror camera's scene (state, episode attributes), none for a real camera (no connection
    is needed for either)."""

    class Blind(Camera):
        def start(self):
            pass

        def read(self, joints=None):
            return np.zeros((32, 32, 3), np.uint8)

        def stop(self):
            pass

    real = FrankaRobot(camera=Blind(32), image_size=32)
    assert real.task is None and real.camera_view is None and real.episode_attrs == {}
    mirror = SimCamera("reach", 32)
    robot = FrankaRobot(camera=mirror, image_size=32)
    assert isinstance(robot.task, Task) and robot.task is mirror.sim.task
    mirror.start()
    try:
        mirror.reset(seed=3)
        assert np.allclose(robot.task.state().goal, robot.episode_attrs["goal"])
    finally:
        mirror.stop()


def test_unreachable_host_fails_fast():
    t0 = time.monotonic()
    with pytest.raises(FrankaError, match="cannot reach a Franka controller"):
        _franka("127.0.0.1").connect()  # nothing listens on 1337 here
    assert time.monotonic() - t0 < 5


def test_mismatch_is_refused_before_connecting():
    """A discrete policy and a continuous arm: refused without touching the (absent) host."""

    robot = _franka("127.0.0.1", action_space=ActionSpace("continuous", 0.05))
    with pytest.raises(EilError, match="discrete actions but the franka robot takes continuous"):
        check_fits(RandomAgent(ActionSpace("discrete", 0.02), 32), robot)
    assert not robot.connected


def test_settling_reads_the_positions_not_a_velocity_that_never_reads_zero():
    """franky-sim reports 0.077 rad/s on joint 7 of an arm at rest: a still arm whose
    positions do not move is still after one window; one whose positions move waits."""

    robot = _franka("127.0.0.1", settle_s=0.3)
    reads = {"n": 0}

    def state(step_rad: float):
        def read():
            reads["n"] += 1
            q = np.full(7, 0.1) + step_rad * reads["n"]
            return SimpleNamespace(q=q, dq=np.array([0, 0, 0, 0, 0, 0, 0.077]))

        return read

    robot._state = state(0.0)
    robot._settle()
    assert reads["n"] == 2  # one window: still
    reads["n"] = 0
    robot._state = state(0.01)  # 0.01 rad a window of 0.03 s: 0.3 rad/s
    robot._settle()
    assert reads["n"] > 2  # waited for it to stop, until settle_s


def _deploy_random(backend, server, out, *args):
    """``eil deploy`` of the random policy on the sim, or on franky-sim with the sim camera."""
    extra = ["--host", server.host, "--camera", "sim"] if backend == "franka" else []
    return run_eil("deploy", "--robot", backend, *extra, "--policy", "random", *args, "--out", out)


def _jsonl(path):
    return [json.loads(line) for line in path.read_text().splitlines()]


def _first_attempts(path):
    """The motions sent.jsonl records, each once (a retry after a reflex is logged again)."""
    return [m for m in _jsonl(path) if m.get("attempt", 0) == 0]


@pytest.mark.parametrize("backend", ["franka", "sim"])
def test_deploy_random_policy(backend, server, tmp_path):
    r = _deploy_random(backend, server, tmp_path / "run", "--task", "reach", "--max-steps", "8")
    assert r.returncode == 0, r.stderr[-2000:]
    steps = _jsonl(tmp_path / "run" / "steps.jsonl")
    assert len(steps) == 8 and all("joint_target" in s for s in steps)
    report = json.loads((tmp_path / "run" / "report.json").read_text())
    assert report["steps"] == 8 and "min_distance" in report["metrics"]
    if backend == "franka":
        sent = _first_attempts(tmp_path / "run" / "sent.jsonl")
        assert len(sent) == 9  # homing + 8 steps


@pytest.mark.parametrize("backend", ["franka", "sim"])
def test_deploy_trials_from_successive_scene_seeds(backend, server, tmp_path):
    """--episodes 2: two trials from seeds 7 and 8, each logged and scored, and the arm
    homed before each (Table 4's trials on franky-sim)."""
    more = ["--task", "reach", "--max-steps", "4", "--episodes", "2", "--seed", "7"]
    r = _deploy_random(backend, server, tmp_path / "run", *more)
    assert r.returncode == 0, r.stderr[-2000:]
    report = json.loads((tmp_path / "run" / "report.json").read_text())
    trials = report["trials"]
    assert [t["seed"] for t in trials] == [7, 8]
    assert all("min_distance" in t["metrics"] for t in trials)
    wins = [t["metrics"]["success"] for t in trials]
    assert report["success_rate"] == pytest.approx(sum(wins) / 2)
    assert "metrics" not in report  # one trial's metrics are not the deployment's
    assert f"success: {sum(wins)} of 2 trials" in r.stdout
    steps = _jsonl(tmp_path / "run" / "steps.jsonl")
    per_trial = [sum(s["episode"] == k for s in steps) for k in range(2)]
    assert per_trial == [t["steps"] for t in trials] and report["steps"] == len(steps)
    if backend == "franka":
        sent = _first_attempts(tmp_path / "run" / "sent.jsonl")
        assert len(sent) == 2 + len(steps)  # a homing before each trial, then its steps


@pytest.mark.parametrize("backend", ["franka", "sim"])
def test_dry_run_sends_nothing(backend, server, tmp_path):
    r = _deploy_random(backend, server, tmp_path / "run", "--max-steps", "4", "--dry-run")
    assert r.returncode == 0, r.stderr[-2000:]
    steps = _jsonl(tmp_path / "run" / "steps.jsonl")
    assert len(steps) == 4 and all(s["dry_run"] for s in steps)
    if backend == "franka":
        assert all(e.get("dry_run") for e in _jsonl(tmp_path / "run" / "sent.jsonl"))


def test_sim_backend_fault_cases(tmp_path):
    """The same faults on the sim backend: NaN refused, the box clamps, unknown robot."""

    with SimRobot("reach", action_space=ActionSpace("continuous", 0.05), image_size=32) as robot:
        robot.reset(seed=0)
        with pytest.raises(ActionError, match="NaN"):
            robot.act(np.array([0.0, np.inf, 0.0]))
        for _ in range(6):
            applied = robot.act(np.array([0.0, 0.0, -1.0], np.float32))
        assert applied.clamped and applied.target_pos[2] >= SafetyLimits().workspace_low[2] - 1e-9
    r = run_eil("deploy", "--robot", "ur5", "--policy", "random", "--out", tmp_path / "x")
    assert r.returncode == 2 and "robot" in r.stderr


def test_server_killed_mid_run_is_a_clear_error():
    pytest.importorskip("franky")
    sim = FrankySim()
    try:
        with _franka(sim.host, action_space=ActionSpace("discrete", 0.02)) as robot:
            robot.reset(seed=0)
            robot.act(np.int64(0))
            sim.stop()
            t0 = time.monotonic()
            with pytest.raises(FrankaError, match="lost the Franka"):
                for _ in range(5):
                    robot.act(np.int64(1))
            assert time.monotonic() - t0 < 30
    finally:
        sim.stop()


def test_realsense_through_the_sdk(tmp_path):
    """A recording made with the SDK's software device plays through RealSenseCamera's
    pipeline; at its end the frame timeout fires; with no camera, a clear error."""
    rs = pytest.importorskip("pyrealsense2", exc_type=ImportError)
    path = str(tmp_path / "colour.db3")
    _record(rs, path, frames=10)
    cam = RealSenseCamera(image_size=16, bag=path, timeout_s=2.0)  # the first frame too
    cam.start()
    frame = cam.read()
    assert frame.shape == (16, 16, 3) and frame.dtype == np.uint8
    with pytest.raises(CameraError, match="no camera frame within"):
        for _ in range(20):
            cam.read()
    cam.stop()
    if len(rs.context().query_devices()) == 0:
        with pytest.raises(CameraError, match="no RealSense found"):
            RealSenseCamera().start()


def _record(rs, path, frames):
    dev = rs.software_device()
    sensor = dev.add_sensor("Color")
    intr = rs.intrinsics()
    intr.width, intr.height, intr.ppx, intr.ppy, intr.fx, intr.fy = 64, 48, 32, 24, 50, 50
    intr.model, intr.coeffs = rs.distortion.none, [0] * 5
    vs = rs.video_stream()
    vs.type, vs.index, vs.uid, vs.width, vs.height = rs.stream.color, 0, 0, 64, 48
    vs.fps, vs.bpp, vs.fmt, vs.intrinsics = 30, 3, rs.format.rgb8, intr
    profile = sensor.add_video_stream(vs)
    recorder = rs.recorder(path, dev)
    sensor.open(profile)
    sensor.start(rs.frame_queue())
    for i in range(frames):
        f = rs.software_video_frame()
        f.pixels = np.full((48, 64, 3), 20 * i, np.uint8).tobytes()
        f.bpp, f.stride, f.timestamp, f.frame_number = 3, 64 * 3, 33.0 * i, i
        f.domain, f.profile = rs.timestamp_domain.hardware_clock, profile.as_video_stream_profile()
        sensor.on_video_frame(f)
    time.sleep(0.2)
    sensor.stop()
    sensor.close()
    del recorder


KEYS = "w w w e a a a d d d e s n w r r f x a a n q"


def _teleop(tmp_path, *extra):
    keys = tmp_path / "keys.txt"
    keys.write_text(KEYS)
    return run_eil(
        "collect",
        "--task",
        "reach",
        "--teleop",
        "replay",
        "--teleop-file",
        keys,
        "--image-size",
        "32",
        "--out",
        tmp_path / "t.h5",
        *extra,
    )


@pytest.mark.parametrize("backend", ["sim", "franka"])
def test_teleop_replay_collects_labelled_episodes(backend, server, tmp_path):
    extra = ["--host", server.host, "--camera", "sim"] if backend == "franka" else []
    r = _teleop(tmp_path, "--robot", backend, *extra)
    assert r.returncode == 0, r.stderr[-2000:]
    with Dataset(tmp_path / "t.h5") as ds:
        assert len(ds) == 2 and ds.attrs["action_space"] == "discrete"
        first, second = ds[0], ds[1]  # the discarded attempt between them left nothing
        assert first.actions.tolist() == [0, 0, 0, 2, 2, 2, 3, 3, 3, 1]
        assert first.extraneous.tolist() == [False] * 3 + [True] * 6 + [False]
        assert second.actions.tolist() == [2, 2] and not second.extraneous.any()
        assert first.rgb.shape == (10, 32, 32, 3)
        # the scene the sim (or the sim camera) filmed is recorded, so its demos may be
        # mirrored as the scripted ones are
        assert ds.attrs["config"]["task"]["name"] == "reach"
        assert mirror_refusal(tmp_path / "t.h5", ds.attrs) is None


@pytest.mark.parametrize("backend", ["sim", "franka"])
def test_scripted_teleop_drives_as_the_expert_with_its_segments_marked(backend, server, tmp_path):
    """The paper's real-robot collection played by a script: the discrete expert's keys, its
    extraneous segments marked, succeed on the sim and on franky-sim (judged on the sim
    camera's scene) and label the frames the expert's demonstrator labels."""

    extra = ["--host", server.host, "--camera", "sim"] if backend == "franka" else []
    # one episode on franky-sim, whose motions take real time (18 s an episode)
    episodes = 1 if backend == "franka" else 2
    out = tmp_path / "s.h5"
    r = run_eil(
        "collect", "--task", "reach", "--teleop", "script", "--episodes", str(episodes),
        "--image-size", "32", "--robot", backend, "--out", out, *extra,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr[-2000:]
    with Dataset(out) as ds:
        assert len(ds) == episodes and ds.attrs["teleop"]
        for ep in ds:
            assert ep.attrs["success"], ep.attrs
            assert 0 < ep.extraneous.sum() < len(ep)
            # one segment: away and back, the labelled frames in one stretch
            starts = np.flatnonzero(np.diff(ep.extraneous.astype(int)) == 1)
            assert len(starts) <= 1, ep.extraneous.tolist()
        assert not ds.attrs["perfect"]
    if backend == "sim":  # --perfect: no segment, and the file says so
        r = run_eil(
            "collect", "--task", "reach", "--teleop", "script", "--perfect", "--episodes", "1",
            "--image-size", "32", "--out", tmp_path / "p.h5",
        )  # fmt: skip
        assert r.returncode == 0, r.stderr[-2000:]
        with Dataset(tmp_path / "p.h5") as ds:
            assert ds.attrs["perfect"] and not ds[0].extraneous.any()


def test_teleop_bad_key_file(tmp_path):
    keys = tmp_path / "k.txt"
    keys.write_text("w w jump")
    r = run_eil("collect", "--teleop", "replay", "--teleop-file", keys, "--out", tmp_path / "t.h5")
    assert r.returncode == 2 and "'jump', not a teleop key" in r.stderr
    assert not (tmp_path / "t.h5").exists()
