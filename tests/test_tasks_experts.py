import numpy as np
import pytest

from eil import EilError
from eil.config import load_task_config
from eil.robots.actions import ActionError, ActionSpace
from eil.robots.base import Applied, Observation
from eil.robots.loop import EpisodeLog, Step
from eil.robots.task import Task, TaskState
from eil.robots.trace import TaskTrace
from eil.seeding import episode_seeds
from eil.sim import SimRobot
from eil.sim.experts import PushExpert, ReachExpert, make_expert
from eil.sim.tasks import Push, Reach, Stir, make_task
from eil.stages.collect import CollectConfig, EpisodeCollector, iter_episodes, make_config

TASKS = ["reach", "push", "stir"]


@pytest.mark.parametrize("kind", ["continuous", "discrete"])
@pytest.mark.parametrize("task", TASKS)
def test_default_extraneous_share_in_paper_range(task, kind):
    collector = EpisodeCollector(make_config(task, episodes=6, action_space=kind, seed=5))
    try:
        episodes = [collector.collect(i) for i in range(6)]
    finally:
        collector.close()
    share = sum(int(e.extraneous.sum()) for e in episodes) / sum(len(e) for e in episodes)
    assert 0.20 <= share <= 0.35, share
    for e in episodes:  # one contiguous labelled run per episode (count: 1)
        runs = np.flatnonzero(np.diff(np.r_[0, e.extraneous.astype(int), 0]) == 1)
        assert len(runs) == 1


def _segment_ends(within: bool) -> list[int]:
    """Task frames after the segment in each of 8 discrete Reach demos (about 17 moves,
    segments drawn to start up to move 25), with segments drawn within the expert's own
    task or by ``extraneous.start`` alone."""
    task = load_task_config("reach")
    extraneous = task.extraneous.model_copy(update={"start_within_task": within})
    config = CollectConfig(
        task=task.model_copy(update={"extraneous": extraneous}),
        episodes=8,
        action_space="discrete",
        seed=1,
    )
    episodes = list(iter_episodes(config))
    return [len(e) - 1 - int(np.flatnonzero(e.extraneous)[-1]) for e in episodes]


def test_segments_start_within_the_experts_own_task():
    """Every segment leaves the task and comes back to it, as the paper's segments are
    inserted at random timesteps of a demo: drawn by ``start`` alone, a short demo whose
    expert is done before the drawn start gets its segment at the very end."""
    assert min(_segment_ends(within=True)) >= 1
    assert _segment_ends(within=False).count(0) >= 2


@pytest.mark.parametrize("task", TASKS)
def test_labels_cover_exactly_the_injected_segment(task):
    """Same scene with and without injection: identical until the first labelled frame,
    different from it on, and the gripper is back where it left when the label ends."""
    kw = {"episodes": 3, "seed": 11}
    noisy = EpisodeCollector(make_config(task, **kw))
    clean = EpisodeCollector(make_config(task, perfect=True, **kw))
    try:
        for i in range(3):
            a, b = noisy.collect(i), clean.collect(i)
            assert not b.extraneous.any()
            idx = np.flatnonzero(a.extraneous)
            start, end = int(idx[0]), int(idx[-1]) + 1
            assert end - start == len(idx)  # contiguous
            np.testing.assert_array_equal(a.obs["rgb"][: start + 1], b.obs["rgb"][: start + 1])
            np.testing.assert_array_equal(a.actions[:start], b.actions[:start])
            assert not np.allclose(a.actions[start], b.actions[start])
            pos = a.obs["ee_pos"]
            away = np.linalg.norm(pos[start:end] - pos[start], axis=1).max()
            assert away > 0.05  # it really left
            back = pos[end] if end < len(pos) else None
            assert back is not None and np.linalg.norm(back - pos[start]) < 0.01
    finally:
        noisy.close()
        clean.close()


@pytest.mark.parametrize("kind", ["continuous", "discrete"])
@pytest.mark.parametrize("task", TASKS)
def test_expert_succeeds_quick(task, kind):
    collector = EpisodeCollector(make_config(task, episodes=5, perfect=True, action_space=kind))
    try:
        wins = sum(collector.collect(i).attrs["success"] for i in range(5))
    finally:
        collector.close()
    assert wins >= 4


def _push_expert(kind="continuous"):
    cfg = load_task_config("push")
    expert = PushExpert(Push(cfg), ActionSpace(kind, cfg.step_m[kind]))
    expert.reset()
    return expert, cfg


def test_continuous_push_expert_has_no_sharp_switches():
    """Where the gripper stands 1 mm further, the continuous expert asks for nearly the same
    displacement, across every phase (approach, descent, push): a clone cannot copy a
    switch between two phases that frames a millimetre apart do not show."""

    expert, cfg = _push_expert()
    rng = np.random.default_rng(0)
    centre = np.array(cfg.centre)
    worst = 0.0
    for _ in range(3000):
        cube = centre[:2] + rng.uniform(-0.12, 0.12, 2)
        goal = centre[:2] + rng.uniform(-0.12, 0.12, 2)
        if np.linalg.norm(goal - cube) < 0.08:
            continue
        state = TaskState(goal=np.r_[goal, 0.02], object_pos=np.r_[cube, 0.02])
        ee = np.r_[cube + rng.uniform(-0.08, 0.08, 2), rng.uniform(0.02, 0.1)]
        step = rng.normal(size=3)
        step *= 0.001 / np.linalg.norm(step)
        expert.done = False
        a = expert.displacement(ee, state)
        b = expert.displacement(ee + step, state)
        worst = max(worst, float(np.linalg.norm(a - b)))
    assert worst < 0.008, worst  # under 8 mm of change for 1 mm of gripper


def test_push_demos_end_once_the_cube_is_home():
    """Every continuous demo ends the same way, the moment the task is done: the cube within
    2 cm of the goal, the gripper still at push height and pushing, and no frame of holding
    still (frames that held still, for the rest of the demo or for 3 frames, taught a clone
    to stop short of the goal)."""

    cfg = load_task_config("push")
    collector = EpisodeCollector(make_config("push", episodes=4, perfect=True, seed=3))
    try:
        for i in range(4):
            ep = collector.collect(i)
            assert ep.attrs["metrics"]["success_final"], i
            assert ep.attrs["metrics"]["final_distance"] < 0.02, i
            assert len(ep) < cfg.episode_steps, (i, len(ep))
            assert np.abs(ep.actions).max(axis=1).min() > 0, i  # never a still frame
            assert ep.obs["ee_pos"][-1, 2] < cfg.push_height_m + 0.01
    finally:
        collector.close()


def test_discrete_demo_ends_where_its_expert_would_hold_still():
    """Six moves have no "stay": a zero displacement is refused, not read as "front", and a
    discrete Reach or Push demo ends once its task is done (Reach: no move brings the
    gripper closer; before, it stepped to and fro about the goal for most of the demo)."""

    with pytest.raises(ActionError, match="zero displacement"):
        ActionSpace("discrete").from_displacement(np.zeros(3))
    for task, episodes in (("reach", 3), ("push", 2)):
        config = make_config(task, episodes=episodes, perfect=True, action_space="discrete", seed=3)
        collector = EpisodeCollector(config)
        try:
            for i in range(episodes):
                ep = collector.collect(i)
                assert ep.attrs["success"], (task, i)
                assert len(ep) < config.task.episode_steps, (task, i, len(ep))
                if task == "reach":  # within half a move along each axis
                    final = ep.attrs["metrics"]["final_distance"]
                    assert final < config.space.step_m, (i, final)
        finally:
            collector.close()


@pytest.mark.parametrize("task", TASKS)
def test_discrete_expert_moves_depend_on_the_scene_alone(task):
    """The same scene calls for the same move whatever came before: each frame's move, asked
    again of a fresh expert in another order, is the same (Stir once it is on its orbit).
    Before, Push kept to the axis it chose first, and Stir and Reach took turns between two
    axes from frame to frame. Reach also goes one axis at a time, y, then x, then z."""

    config = make_config(task, episodes=1, perfect=True, action_space="discrete", seed=7)
    collector = EpisodeCollector(config)
    robot, space = collector.robot, config.space
    try:
        for i in range(3):
            obs = robot.reset(seed=episode_seeds(config.seed, i)[0])
            expert = make_expert(robot.task, space)
            expert.reset()
            frames = []
            for _ in range(config.task.episode_steps):
                ee, state = obs.ee_pos.astype(np.float64), robot.task.state()
                entering = getattr(expert, "angle", 0.0) is None  # Stir, on its way in
                d = expert.displacement(ee, state)
                if expert.done:
                    break
                move = space.from_displacement(d)
                if not entering:
                    frames.append((ee, state, move))
                robot.act(move)
                obs = robot.observe()
            assert len(frames) > 10, (task, i, len(frames))
            fresh = make_expert(robot.task, space)
            fresh.reset()
            fresh.angle = 0.0  # Stir: entered (the others have no such attribute)
            for k in np.random.default_rng(i).permutation(len(frames)):
                ee, state, move = frames[k]
                assert space.from_displacement(fresh.displacement(ee, state)) == move, (i, k)
            if task == "reach":
                ranks = [ReachExpert.AXIS_ORDER.index(int(m) // 2) for _, _, m in frames]
                assert ranks == sorted(ranks), ranks
            if task == "push":
                _assert_along_before_across(frames, robot.task.config)
    finally:
        collector.close()


def _assert_along_before_across(frames, cfg):
    """Discrete Push gets behind the cube along the push axis first, then across onto its
    line: in each stretch of level moves above the cube, no move along the push axis comes
    after one across it, so its path does not come back on itself over the cube. Moves
    below the cube's top push it."""
    stretches, current = [], []
    for ee, state, move in frames:
        delta = state.goal[:2] - state.object_pos[:2]
        axis = PushExpert.push_axis(delta, cfg.discrete_stop_m)
        if int(move) // 2 == 2 or ee[2] < cfg.cube_size_m or axis is None:
            stretches, current = stretches + [current], []
        else:
            current.append(0 if int(move) // 2 == axis else 1)
    stretches.append(current)
    assert any(1 in s for s in stretches), stretches  # it did get across at least once
    assert all(s == sorted(s) for s in stretches), stretches


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["continuous", "discrete"])
@pytest.mark.parametrize("task", TASKS)
def test_expert_succeeds_98_of_100(task, kind):
    config = make_config(task, episodes=100, perfect=True, action_space=kind)
    wins = sum(ep.attrs["success"] for ep in iter_episodes(config, workers=2))
    assert wins >= 98, wins


def test_stir_metric_rewards_orbiting_not_sitting():
    task = Stir(load_task_config("stir"))
    task.goal = np.array([0.5, 0.0, 0.04])
    angles = np.linspace(0, 3.0, 50)
    orbit = np.stack([0.5 + 0.1 * np.cos(angles), 0.1 * np.sin(angles), np.full(50, 0.04)], 1)
    good = task.metrics(orbit, None)
    assert good["success"] and good["deviation"] < 1e-9 and good["swept_rad"] == pytest.approx(3.0)
    still = task.metrics(np.repeat(orbit[:1], 50, axis=0), None)
    assert not still["success"] and still["swept_rad"] == 0.0
    far = task.metrics(orbit + [0, 0, 0.2], None)
    assert not far["success"]


def test_reach_and_push_metrics():
    reach = Reach(load_task_config("reach"))
    reach.goal = np.zeros(3)
    traj = np.array([[0.3, 0, 0], [0.01, 0, 0], [0.04, 0, 0]])
    m = reach.metrics(traj, None)
    assert m["success"] and m["min_distance"] == pytest.approx(0.01)
    assert m["reached"] and m["success_final"]
    # the cube passes the goal (its height does not count) and is pushed on: reached, but not
    # there at the end; which one is "success" is the task's success_at
    through = np.array([[0.2, 0, 0], [0.03, 0, 0.1], [0.06, 0, 0]])
    push = Push(load_task_config("push"))
    push.goal = np.zeros(3)
    m = push.metrics(np.zeros((3, 3)), through)
    assert m["success"] and m["reached"] and not m["success_final"]
    assert m["min_distance"] == pytest.approx(0.03) and m["final_distance"] == pytest.approx(0.06)
    strict = Push(load_task_config("push").model_copy(update={"success_at": "final"}))
    strict.goal = np.zeros(3)
    m = strict.metrics(np.zeros((3, 3)), through)
    assert not m["success"] and m["reached"]
    never = push.metrics(np.zeros((2, 3)), np.array([[0.2, 0, 0], [0.07, 0, 0]]))
    assert not never["success"] and not never["reached"]


def test_task_config_errors_name_the_key(tmp_path):
    bad = tmp_path / "reach.yaml"
    bad.write_text("episode_stepz: 10\n")
    with pytest.raises(EilError, match="unknown key 'episode_stepz'"):
        load_task_config("reach", bad)
    bad.write_text("episode_steps: many\n")
    with pytest.raises(EilError, match="key 'episode_steps'"):
        load_task_config("reach", bad)
    with pytest.raises(EilError, match="unknown task"):
        load_task_config("fold")
    bad.write_text("success_at: sometime\n")
    with pytest.raises(EilError, match="key 'success_at'"):
        load_task_config("reach", bad)
    bad.write_text("success_at: final\n")  # Stir's success is its own rule
    with pytest.raises(EilError, match="unknown key 'success_at'"):
        load_task_config("stir", bad)
    bad.write_text("extraneous: {away_steps: {discrete: 4}}\n")
    with pytest.raises(EilError, match="away_steps needs both continuous and discrete"):
        load_task_config("reach", bad)
    legs = load_task_config("reach").extraneous.legs
    assert legs("continuous") == (8, 8) and legs("discrete") == (4, 4)


def _log(ee_rows):
    """An EpisodeLog whose observations have TCP positions ``ee_rows`` (the last: final)."""

    def obs(p):
        z = np.zeros(3, np.float32)
        return Observation(np.zeros((2, 2, 3), np.uint8), np.float32(p), z, np.zeros(7), 0.0)

    applied = Applied(np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(7), False)
    steps = [Step(obs(p), np.zeros(3), applied, {}, 0.0, 0.0) for p in ee_rows[:-1]]
    return EpisodeLog(steps, obs(ee_rows[-1]))


def test_task_trace_hands_the_task_both_trails():
    """TaskTrace records the object at the start and after each step, and gives the task the
    gripper trail (float64) and the object trace, one row per observation."""

    class Sliding(Task):
        name = "sliding"

        def __init__(self):
            super().__init__()
            self.x = 0.0

        def state(self):
            return TaskState(goal=np.zeros(3), object_pos=np.array([self.x, 0.0, 0.0]))

        def metrics(self, ee_pos, object_pos):
            return {"ee": ee_pos, "obj": object_pos}

    task = Sliding()
    trace = TaskTrace(task)
    trace.start()
    for _ in range(2):
        task.x += 0.1
        trace.record()
    rows = [[0.5, 0, 0.1], [0.5, 0.01, 0.1], [0.5, 0.02, 0.1]]
    m = trace.metrics(_log(rows))
    assert m["ee"].dtype == np.float64 and m["ee"].shape == (3, 3)
    np.testing.assert_array_equal(m["ee"], np.float32(rows).astype(np.float64))
    np.testing.assert_allclose(m["obj"][:, 0], [0.0, 0.1, 0.2])
    with pytest.raises(Exception, match="object trace has 3 positions but the episode 4"):
        trace.metrics(_log(rows + [[0.5, 0.03, 0.1]]))
    none = TaskTrace(None)  # a real scene: nothing recorded, no metrics
    none.start()
    none.record()
    assert none.metrics(_log(rows)) == {} and none.object_pos is None


def test_sim_robot_is_given_its_task(sim_robot):
    """A SimRobot takes a SimTask (or a config or name, through make_task); its episode
    attributes are what the task's last reset placed."""

    task = make_task("push")
    robot = SimRobot(task, image_size=32)
    assert robot.task is task and isinstance(task, (Push, Task))
    assert robot.task_config is task.config and robot.episode_attrs == {}
    with robot:
        robot.reset(seed=4)
        assert robot.episode_attrs is task.episode_attrs
        assert set(task.episode_attrs) == {"goal", "object_start"}
        np.testing.assert_array_equal(task.state().object_pos, task.episode_attrs["object_start"])
    assert isinstance(sim_robot.task, Task) and sim_robot.task.name == "reach"
