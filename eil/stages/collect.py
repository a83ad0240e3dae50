"""Scripted collection on the sim backend: one episode = reset, run the shared control loop
with the expert (plus injected extraneous segments), record. Parallel over processes; each
episode's randomness comes from (seed, episode index) alone, so the dataset is the same
whatever the number of workers."""

from __future__ import annotations

import ctypes
import multiprocessing as mp
import os
import signal
import sys
from collections import deque
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import Field

from eil import EilError
from eil.choices import ActionKind, Render
from eil.config import Strict, TaskConfig, load_task_config, validate
from eil.data.dataset import DatasetWriter, EpisodeData
from eil.data.episode import episode_data
from eil.robots.actions import ActionSpace
from eil.robots.loop import run_episode
from eil.robots.registry import available_robots
from eil.robots.trace import TaskTrace
from eil.seeding import episode_seeds


class CollectConfig(Strict):
    """Everything that determines a collected dataset (stored in the file's attrs)."""

    robot: Literal["sim"] = "sim"
    task: TaskConfig
    episodes: int = Field(40, ge=1, le=100_000)
    perfect: bool = False
    action_space: ActionKind = "continuous"
    step_m: float | None = Field(None, gt=0, le=0.2)
    image_size: int = Field(84, ge=16, le=1024)
    render: Render = "fast"
    seed: int = Field(0, ge=0)

    @property
    def space(self) -> ActionSpace:
        step = self.step_m if self.step_m is not None else self.task.step_m[self.action_space]
        return ActionSpace(self.action_space, step)


def make_config(task: str, task_file: Path | None = None, **kwargs) -> CollectConfig:
    return validate(
        CollectConfig, {"task": load_task_config(task, task_file), **kwargs}, "collect options"
    )


class EpisodeCollector:
    """Owns one connected sim robot, its demonstrator and the trace of its task; collects
    episodes by index."""

    def __init__(self, config: CollectConfig):
        # pybullet prints its build banner (on stderr) when imported: only once collection
        # starts, so that an option refused before then is the one line on stderr
        from eil.sim import SimRobot
        from eil.sim.experts import Demonstrator

        self.config = config
        self.robot = SimRobot(
            task=config.task,
            action_space=config.space,
            image_size=config.image_size,
            render=config.render,
        ).connect()
        extraneous = None if config.perfect else config.task.extraneous
        self.demonstrator = Demonstrator(self.robot, extraneous)
        # the expert alone, whose dry run in each scene says how long its task is there
        within = extraneous is not None and extraneous.count > 0 and extraneous.start_within_task
        self.expert_alone = Demonstrator(self.robot, None) if within else None
        self.trace = TaskTrace(self.robot.task)

    def task_steps(self, scene_seed: int) -> int:
        """How many steps the expert alone takes in the scene of ``scene_seed``, counted up
        to one past the latest start ``extraneous.start`` allows (beyond it the count
        changes no draw): a dry run, its frames discarded."""
        alone = self.expert_alone
        enough = min(self.config.task.extraneous.start[1] + 1, alone.max_steps)
        obs = self.robot.reset(seed=scene_seed)
        alone.reset(np.random.default_rng(0))  # draws nothing: it has no segments
        return len(run_episode(self.robot, alone, obs, enough))

    def collect(self, index: int) -> EpisodeData:
        cfg, robot, dem, trace = self.config, self.robot, self.demonstrator, self.trace
        scene_seed, inject_rng = episode_seeds(cfg.seed, index)
        steps = None if self.expert_alone is None else self.task_steps(scene_seed)
        obs = robot.reset(seed=scene_seed)
        dem.reset(inject_rng, task_steps=steps)
        trace.start()
        log = run_episode(robot, dem, obs, dem.max_steps, on_step=trace.record)
        if len(log) == 0:
            raise EilError(f"episode {index}: the expert produced no steps")
        attrs = {"episode": index, "seed": scene_seed, **robot.episode_attrs}
        return episode_data(log, cfg.action_space, trace.metrics(log), attrs, trace.object_pos)

    def close(self) -> None:
        self.robot.close()


_collector: EpisodeCollector | None = None
PR_SET_PDEATHSIG = 1  # <linux/prctl.h>


def die_with_parent(parent_pid: int) -> None:
    """Have the kernel SIGKILL this process when its parent dies (Linux ``prctl``), so that
    no worker outlives a killed ``eil collect``; exit at once if the parent is already gone
    (it may die before the request is made, and then this process has a new parent)."""
    if sys.platform.startswith("linux"):
        libc = ctypes.CDLL(None, use_errno=True)
        sig = ctypes.c_ulong(int(signal.SIGKILL))
        zero = ctypes.c_ulong(0)
        if libc.prctl(PR_SET_PDEATHSIG, sig, zero, zero, zero) != 0:
            raise OSError(ctypes.get_errno(), "prctl(PR_SET_PDEATHSIG) failed")
    if os.getppid() != parent_pid:
        os._exit(1)


def _init_worker(config: CollectConfig, parent_pid: int) -> None:
    global _collector
    die_with_parent(parent_pid)
    # Ctrl-C reaches the whole process group: the parent handles it and stops the workers
    # (SIGTERM stays fatal: the executor stops a broken pool's workers with it)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _collector = EpisodeCollector(config)


def _collect_in_worker(index: int) -> EpisodeData:
    return _collector.collect(index)


def iter_episodes(config: CollectConfig, workers: int = 1) -> Iterator[EpisodeData]:
    """Episodes 0..N-1 in order, from ``workers`` processes (1: in this process)."""
    if workers <= 1:
        collector = EpisodeCollector(config)
        try:
            for i in range(config.episodes):
                yield collector.collect(i)
        finally:
            collector.close()
        return
    executor = ProcessPoolExecutor(
        workers,
        mp_context=mp.get_context("spawn"),
        initializer=_init_worker,
        initargs=(config, os.getpid()),
    )
    try:
        # in index order, so the file is the same for any number of workers; not
        # executor.map: its iterator cancels the futures from this thread when interrupted,
        # and the pool's manager thread, finding the stopped workers, then fails to set an
        # error on them (InvalidStateError, a traceback at exit); shutdown() below has the
        # manager thread cancel them itself
        pending = deque(executor.submit(_collect_in_worker, i) for i in range(config.episodes))
        while pending:
            yield pending.popleft().result()  # popped: an episode yielded is not held here
    except BrokenProcessPool:
        raise EilError("a collection worker died (out of memory or failed to start)") from None
    finally:
        # shutdown() lets running episodes finish; after Ctrl-C or an error, stop them now
        # (private attribute: ProcessPoolExecutor has no public terminate before 3.14; it is
        # None once shutdown() has run, so take the processes first)
        procs = list((executor._processes or {}).values())
        executor.shutdown(wait=False, cancel_futures=True)
        for proc in procs:
            proc.terminate()


def collect(
    config: CollectConfig,
    out: Path,
    workers: int = 1,
    force: bool = False,
    progress: Callable[[EpisodeData], None] | None = None,
) -> Path:
    """Collect ``config.episodes`` demonstrations into the HDF5 file ``out`` (atomically)."""
    if workers < 1:
        raise EilError(f"--workers must be at least 1, got {workers}")
    space = config.space
    attrs = {
        "task": config.task.name,
        "robot": config.robot,
        "action_space": space.kind,
        "step_m": space.step_m,
        "image_size": config.image_size,
        "perfect": config.perfect,
        "config": config.model_dump(mode="json"),
    }
    with DatasetWriter(Path(out), attrs, force=force) as writer:
        for episode in iter_episodes(config, workers):
            writer.add(episode)
            if progress is not None:
                progress(episode)
    return Path(out)


def check_robot(robot: str) -> None:
    """A robot backend that exists (scripted collection then needs ``sim``; teleoperation
    takes ``sim`` or ``franka``)."""
    if robot not in available_robots():
        raise EilError(f"unknown robot {robot!r} (available: {', '.join(available_robots())})")
