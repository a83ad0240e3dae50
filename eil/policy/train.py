"""Behaviour cloning: on all frames (BC), on a selection (EIL) or on perfect demos (Oracle).
Held-out demos for validation, best and last checkpoints, resume, deterministic on CPU, and
data-parallel under torchrun."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Literal

import numpy as np
import torch
from pydantic import Field

from eil import EilError
from eil import checkpoint as files
from eil import distributed as dist
from eil.align.files import load_selection
from eil.config import Strict
from eil.data.dataset import Dataset
from eil.files import checksum
from eil.policy.augment import augment
from eil.policy.data import Frames, load_frames
from eil.policy.model import PolicyConfig, PolicyNet
from eil.runs import RunDir
from eil.training import check_finite, plot_history, resolve_device, run_training

FORMAT = "eil-policy/1"


class BCTrainConfig(Strict):
    data: Path
    selection: Path | None = None
    val_demos: int = Field(4, ge=0)
    backbone: Literal["resnet18", "conv"] = "resnet18"
    backbone_weights: Path | None = None
    use_state: bool = False
    state_velocity: bool = True
    epochs: int = Field(20, ge=1)
    # total optimizer steps; when set, the epoch count follows from the data size, so BC
    # (all frames), EIL (a selection) and the Oracle (perfect demos) get the same updates
    steps: int | None = Field(None, ge=1)
    batch_size: int = Field(32, ge=1)
    lr: float = Field(3e-4, gt=0)
    # continuous actions: l2 (the paper) or huber (robust to the few frames far from the
    # rest, e.g. extraneous ones a selection left in)
    loss: Literal["l2", "huber"] = "l2"
    weight_decay: float = Field(1e-4, ge=0)
    augment: bool = True
    seed: int = 0
    device: Literal["auto", "cpu", "cuda"] = "auto"


def save_policy(path: Path, *, model: PolicyNet, blob: dict) -> Path:
    state = {k: v.detach().cpu() for k, v in model.state_dict().items()}
    return files.write(
        path, {"format": FORMAT, "policy_config": model.config.model_dump(), "model": state, **blob}
    )


def load_policy(path: Path, device: str = "cpu") -> tuple[PolicyNet, dict]:
    """A trained policy from a run folder (its best.pt) or a .pt file (with what the agent
    reads: state normalisation and action step)."""
    keys = ("policy_config", "model", "state_mean", "state_std", "step_m")
    blob = files.read(path, FORMAT, "policy", "best.pt", required=keys)
    model = PolicyNet(PolicyConfig.model_validate(blob["policy_config"]))
    model.load_state_dict(blob["model"])
    return model.to(device).eval(), blob


class BCTrainer:
    def __init__(self, cfg: BCTrainConfig, run: RunDir | None, world: dist.World):
        self.cfg, self.run, self.world = cfg, run, world
        with Dataset(cfg.data) as ds:
            n, attrs = len(ds), ds.attrs
        if attrs["action_space"] == "discrete" and cfg.loss != "l2":
            raise EilError(
                f"loss {cfg.loss!r} is for continuous actions; {cfg.data} has discrete ones "
                "(trained with cross-entropy)"
            )
        k = min(cfg.val_demos, n - 1)
        selection = None
        if cfg.selection is not None:
            selection = load_selection(cfg.selection, cfg.data)
        self.train = load_frames(cfg.data, list(range(n - k)), selection)
        self.val = load_frames(cfg.data, list(range(n - k, n)), selection) if k > 0 else None
        self.config = PolicyConfig(
            backbone=cfg.backbone,
            action_space=attrs["action_space"],
            image_size=attrs["image_size"],
            use_state=cfg.use_state,
            state_velocity=cfg.state_velocity,
        )
        self.device = dist.device_for(world, resolve_device(cfg.device))
        torch.manual_seed(cfg.seed)
        self.model = PolicyNet(self.config, cfg.backbone_weights)
        self.model.set_action_stats(self.train.actions.float())
        self.model = self.model.to(self.device)
        self.ddp = dist.wrap(self.model, world)
        self.opt = torch.optim.AdamW(
            self.model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay
        )
        # cosine decay of the learning rate over all batches of all epochs
        self.per_epoch = -(-len(self.train) // (cfg.batch_size * world.size))
        # --steps is the exact number of updates: the last epoch may stop short
        total = cfg.epochs * self.per_epoch if cfg.steps is None else cfg.steps
        self.sched = torch.optim.lr_scheduler.LambdaLR(
            self.opt, lambda i: 0.5 * (1 + math.cos(math.pi * min(i / total, 1.0)))
        )
        self.gen = torch.Generator().manual_seed(cfg.seed)  # same on every rank: same shuffles
        self.aug_gen = torch.Generator().manual_seed(cfg.seed * 1000 + world.rank)
        self.mean = self.train.states.mean(0)
        self.std = self.train.states.std(0).clamp_min(1e-6)
        self.total_steps = total
        self.epoch, self.updates = 0, 0
        self.best = float("inf")
        self.meta = {
            "data": {
                "path": str(cfg.data),
                "sha256": checksum(cfg.data),
                "task": attrs.get("task"),
            },
            "selection": str(cfg.selection) if cfg.selection else None,
            "task": attrs.get("task"),
            # the sim camera the demos were filmed with (None: not recorded, or a real camera)
            "camera": ((attrs.get("config") or {}).get("task") or {}).get("camera"),
            "step_m": float(attrs["step_m"]),
            "train_frames": len(self.train),
        }

    def _batch(self, frames: Frames, idx: torch.Tensor, train: bool):
        rgb = frames.rgb[idx]
        if train and self.cfg.augment:
            rgb = augment(rgb, self.aug_gen)
        states = ((frames.states[idx] - self.mean) / self.std).to(self.device)
        return rgb.to(self.device), states, frames.actions[idx].to(self.device)

    @torch.no_grad()
    def validate(self) -> dict:
        if self.val is None:
            return {}
        self.model.eval()
        losses, correct, n = [], 0, 0
        for s in range(0, len(self.val), 256):
            idx = torch.arange(s, min(s + 256, len(self.val)))
            rgb, states, actions = self._batch(self.val, idx, train=False)
            out = self.model(rgb, states)
            losses.append(self.model.loss(out, actions, self.cfg.loss).item() * len(idx))
            if self.config.action_space == "discrete":
                correct += int((out.argmax(-1) == actions).sum())
            n += len(idx)
        self.model.train()
        res = {"val_loss": sum(losses) / n}
        if self.config.action_space == "discrete":
            res["val_accuracy"] = correct / n
        return res

    def _blob(self) -> dict:
        return {
            "train_config": self.cfg.model_dump(mode="json"),
            "state_mean": self.mean,
            "state_std": self.std,
            "epoch": self.epoch,
            "updates": self.updates,
            "best_val": self.best,
            "optimizer": self.opt.state_dict(),
            "scheduler": self.sched.state_dict(),
            "generator": self.gen.get_state(),
            "aug_generator": self.aug_gen.get_state(),
            **self.meta,
        }

    def resume_from(self, path: Path) -> None:
        keys = ("model", "optimizer", "scheduler", "generator", "aug_generator")
        keys += ("epoch", "best_val")
        blob = files.read(path, FORMAT, "policy", "last.pt", required=keys)
        self.model.load_state_dict(blob["model"])
        self.opt.load_state_dict(blob["optimizer"])
        self.sched.load_state_dict(blob["scheduler"])
        self.gen.set_state(blob["generator"])
        self.aug_gen.set_state(blob["aug_generator"])
        self.epoch, self.best = blob["epoch"], blob["best_val"]
        self.updates = blob.get("updates", self.epoch * self.per_epoch)

    def fit(self, on_batch: Callable[[int, int, float], None] | None = None) -> dict:
        cfg, run, world = self.cfg, self.run, self.world
        history = {"loss": [], "val": []}
        if run is not None and run.file("history.json").exists():
            history = run.read_json("history.json")
        self.model.train()
        t0, images = time.perf_counter(), 0
        while self.updates < self.total_steps:
            perm = torch.randperm(len(self.train), generator=self.gen)
            mine = perm[world.rank :: world.size]  # each rank its share of the epoch
            losses = []
            for b, s in enumerate(range(0, len(mine), cfg.batch_size)):
                if self.updates >= self.total_steps:
                    break  # --steps reached inside the last epoch
                rgb, states, actions = self._batch(self.train, mine[s : s + cfg.batch_size], True)
                loss = self.model.loss(self.ddp(rgb, states), actions, cfg.loss)
                self.opt.zero_grad()
                loss.backward()
                self.opt.step()
                self.sched.step()
                self.updates += 1
                losses.append(check_finite(loss.item(), self.updates, "policy training"))
                images += len(rgb) * world.size
                if on_batch is not None:
                    on_batch(self.epoch, b, losses[-1])
            self.epoch += 1
            train_loss = dist.mean(float(np.mean(losses)) if losses else float("nan"), world)
            val = self.validate()
            history["loss"].append([self.updates, train_loss])
            history["val"].append({"step": self.updates, "epoch": self.epoch, **val})
            score = val.get("val_loss", train_loss)
            improved = score < self.best
            self.best = min(self.best, score)
            if run is not None:
                run.log(f"epoch {self.epoch} train_loss {train_loss:.4f} {val}")
                if improved:
                    save_policy(run.file("best.pt"), model=self.model, blob=self._blob())
                save_policy(run.file("last.pt"), model=self.model, blob=self._blob())
                run.write_json("history.json", history)
        elapsed = time.perf_counter() - t0
        final = history["val"][-1] if history["val"] else {}
        metrics = {
            "epochs": self.epoch,
            "steps": self.updates,
            "train_frames": len(self.train),
            "val_frames": len(self.val) if self.val is not None else 0,
            "final_train_loss": history["loss"][-1][1] if history["loss"] else None,
            "final": final,
            "best_val": self.best,
            "train_seconds": elapsed,
            "images_per_s": images / elapsed if elapsed > 0 and images else None,
            "world_size": world.size,
        }
        if run is not None:
            run.write_json("metrics.json", metrics)
            curves = {"val loss": "val_loss", "val accuracy": "val_accuracy"}
            plot_history(history, run.file("loss.png"), curves)
        return metrics


def train_policy(
    cfg: BCTrainConfig,
    out: Path,
    *,
    force: bool = False,
    resume: bool = False,
    on_batch: Callable[[int, int, float], None] | None = None,
    given: set[str] | None = None,
) -> dict:
    """Train a policy into the run folder ``out`` (rank 0 only writes it); ``given``: the
    options set explicitly, which ``resume`` checks against the stored run's."""
    return run_training(
        cfg,
        out,
        force=force,
        resume=resume,
        length_key="epochs" if cfg.steps is None else "steps",  # the length that was given
        make_trainer=lambda c, world: BCTrainer(c, None, world),
        last_checkpoint=lambda folder: (
            folder / "last.pt" if (folder / "last.pt").exists() else None
        ),
        callback=on_batch,
        given=given,
    )
