"""Behaviour cloning: on all frames (BC), on a selection (EIL) or on perfect demos (Oracle).
The trainer's own part: epochs of shuffled batches, validation on held-out demos, the
policy checkpoint; the loop (best and last checkpoints, resume, data-parallel under
torchrun) is ``eil.training``'s."""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import ClassVar

import torch
from pydantic import Field

from eil import EilError
from eil import checkpoint as files
from eil import distributed as dist
from eil.align.files import load_selection
from eil.choices import Backbone, Device, PolicyLoss, PolicyOptimizer
from eil.config import Strict
from eil.data.dataset import Dataset
from eil.files import checksum
from eil.nets import augment
from eil.policy.augment import mirror
from eil.policy.data import Frames, chunk_steps, load_frames
from eil.policy.model import PolicyConfig, PolicyNet
from eil.runs import RunDir
from eil.training import LoopConfig, resolve_device, run_training

FORMAT = "eil-policy/1"
WEIGHT_DECAY = 1e-4  # AdamW's


class BCTrainConfig(Strict):
    data: Path
    selection: Path | None = None
    val_demos: int = Field(4, ge=0)
    backbone: Backbone = "resnet18"
    backbone_weights: Path | None = None
    use_state: bool = False
    state_velocity: bool = True
    epochs: int = Field(20, ge=1)
    # total optimizer steps; when set, the epoch count follows from the data size, so BC
    # (all frames), EIL (a selection) and the Oracle (perfect demos) get the same updates
    steps: int | None = Field(None, ge=1)
    batch_size: int = Field(32, ge=1)
    lr: float = Field(3e-4, gt=0)
    # adamw-cosine: AdamW (weight decay WEIGHT_DECAY) with the learning rate decayed to 0 on
    # a cosine over all updates; adam: plain Adam at a constant rate, as the paper's
    # released code trains its policies
    optimizer: PolicyOptimizer = "adamw-cosine"
    # continuous actions: l2 (the paper) or huber (robust to the few frames far from the
    # rest, e.g. extraneous ones a selection left in)
    loss: PolicyLoss = "l2"
    augment: bool = True
    # the smallest random crop's side, as a fraction of the image (with augment). A Push
    # policy reads where to go from where the cube and the goal stand in the image, and a
    # deep crop moves them by centimetres: its Oracle succeeds in 78 % with 0.8, 87 % with 0.95
    crop_scale: float = Field(0.8, gt=0, le=1)
    # half of each batch seen in a mirror (eil.policy.augment.mirror): only for a task
    # whose config says its scene is mirror-symmetric
    mirror: bool = False
    # actions learned per frame: this step's and the next chunk - 1 of its demo (ACT's
    # chunks; eil.policy.model.PolicyConfig), ensembled over time by the agent
    chunk: int = Field(1, ge=1, le=64)
    seed: int = 0
    device: Device = "auto"

    # options that are fixed now, with the value each is fixed at: an earlier run's
    # config.json may still name them (a resume drops them: eil.training.as_options_now)
    retired: ClassVar[dict] = {"weight_decay": WEIGHT_DECAY}


def _optimizer(model: torch.nn.Module, cfg: BCTrainConfig, total_steps: int):
    """The optimizer and its learning-rate schedule (stepped after every update)."""
    if cfg.optimizer == "adam":
        opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
        return opt, torch.optim.lr_scheduler.LambdaLR(opt, lambda i: 1.0)
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=WEIGHT_DECAY)
    cosine = torch.optim.lr_scheduler.LambdaLR(
        opt, lambda i: 0.5 * (1 + math.cos(math.pi * min(i / total_steps, 1.0)))
    )
    return opt, cosine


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
    """A policy's training, as ``eil.training.fit`` runs it: epochs of shuffled batches
    (every rank the same shuffle, each its share), validated and checkpointed at the end of
    each epoch; the best validation loss (else training loss) gives ``best.pt``."""

    def __init__(self, cfg: BCTrainConfig, run: RunDir | None, world: dist.World):
        self.cfg, self.run, self.world = cfg, run, world
        self.train, self.val, attrs = _load(cfg)
        self.config = PolicyConfig(
            backbone=cfg.backbone,
            action_space=attrs["action_space"],
            image_size=attrs["image_size"],
            use_state=cfg.use_state,
            state_velocity=cfg.state_velocity,
            chunk=cfg.chunk,
        )
        self.device = dist.device_for(world, resolve_device(cfg.device))
        torch.manual_seed(cfg.seed)
        self.model = PolicyNet(self.config, cfg.backbone_weights)
        self.model.set_action_stats(self.train.actions.float())
        self.model = self.model.to(self.device)
        # each frame and its next `chunk - 1` frames in its demo, and which of them exist
        self.train_chunks = chunk_steps(self.train.demo, cfg.chunk)
        self.val_chunks = chunk_steps(self.val.demo, cfg.chunk) if self.val else None
        self.per_epoch = -(-len(self.train) // (cfg.batch_size * world.size))
        # --steps is the exact number of updates: the last epoch may stop short
        self.total_steps = cfg.epochs * self.per_epoch if cfg.steps is None else cfg.steps
        self.opt, self.sched = _optimizer(self.model, cfg, self.total_steps)
        self.gen = torch.Generator().manual_seed(cfg.seed)  # same on every rank: same shuffles
        self.aug_gen = torch.Generator().manual_seed(cfg.seed * 1000 + world.rank)
        self.mean = self.train.states.mean(0)
        self.std = self.train.states.std(0).clamp_min(1e-6)
        self.epoch, self.step, self.best = 0, 0, float("inf")
        self.position = (0, 0)  # (epoch, batch) of the latest batch, for the progress callback
        self._epoch_batches: list[torch.Tensor] = []  # what is left of the epoch
        self.images = 0  # trained on by this run, all ranks together
        self.meta = _meta(cfg, attrs, len(self.train))
        self.loop = LoopConfig(
            what="policy training",
            steps=self.total_steps,
            checkpoint="last.pt",
            best="best.pt",
            loss_per="validation",
            curves={"val loss": "val_loss", "val accuracy": "val_accuracy"},
        )

    def _batch(self, frames: Frames, chunks: tuple, idx: torch.Tensor, train: bool):
        """Images, normalised states, the (B, chunk, ...) actions from each frame on and
        the (B, chunk) mask of those that exist (``chunks``: ``chunk_steps`` of ``frames``)."""
        steps, exists = chunks
        rgb, states, actions = frames.rgb[idx], frames.states[idx], frames.actions[steps[idx]]
        if train and self.cfg.mirror:
            rgb, states, actions = mirror(rgb, states, actions, self.aug_gen)
        if train and self.cfg.augment:
            rgb = augment(rgb, self.aug_gen, min_scale=self.cfg.crop_scale)
        states = ((states - self.mean) / self.std).to(self.device)
        return rgb.to(self.device), states, actions.to(self.device), exists[idx].to(self.device)

    def loss(self, model: torch.nn.Module) -> tuple[torch.Tensor, bool]:
        """The loss of the epoch's next batch; the epoch ends with its last batch, or with
        the last update where the step budget ends inside it."""
        if not self._epoch_batches:  # an epoch begins: a new shuffle, this rank's share
            perm = torch.randperm(len(self.train), generator=self.gen)
            mine = perm[self.world.rank :: self.world.size]
            self._epoch_batches = list(mine.split(self.cfg.batch_size))
            self.position = (self.epoch, -1)
        self.position = (self.epoch, self.position[1] + 1)
        batch = self._epoch_batches.pop(0)
        rgb, states, actions, mask = self._batch(self.train, self.train_chunks, batch, True)
        self.images += len(rgb) * self.world.size
        ends = not self._epoch_batches or self.step + 1 == self.total_steps
        if ends:
            self.epoch += 1
            self._epoch_batches = []
        return self.model.loss(model(rgb, states), actions, self.cfg.loss, mask), ends

    @torch.no_grad()
    def validate(self) -> dict:
        """The epoch, and the loss (and accuracy, discrete actions) on the held-out demos."""
        if self.val is None:
            return {"epoch": self.epoch}
        self.model.eval()
        # the loss: the mean over every (frame, step) that exists, as in training
        losses, steps, correct, n = [], 0, 0, 0
        for s in range(0, len(self.val), 256):
            idx = torch.arange(s, min(s + 256, len(self.val)))
            rgb, states, actions, mask = self._batch(self.val, self.val_chunks, idx, False)
            out = self.model(rgb, states)
            batch_steps = int(mask.sum())
            losses.append(self.model.loss(out, actions, self.cfg.loss, mask).item() * batch_steps)
            if self.config.action_space == "discrete":  # of this step's move
                now = out.view(len(idx), self.config.chunk, -1)[:, 0].argmax(-1)
                correct += int((now == actions[:, 0]).sum())
            steps += batch_steps
            n += len(idx)
        self.model.train()
        res = {"epoch": self.epoch, "val_loss": sum(losses) / steps}
        if self.config.action_space == "discrete":
            res["val_accuracy"] = correct / n
        return res

    def save(self, path: Path) -> None:
        blob = {
            "train_config": self.cfg.model_dump(mode="json"),
            "state_mean": self.mean,
            "state_std": self.std,
            "epoch": self.epoch,
            "updates": self.step,
            "best_val": self.best,
            "optimizer": self.opt.state_dict(),
            "scheduler": self.sched.state_dict(),
            "generator": self.gen.get_state(),
            "aug_generator": self.aug_gen.get_state(),
            **self.meta,
        }
        save_policy(path, model=self.model, blob=blob)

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
        self.step = blob.get("updates", self.epoch * self.per_epoch)

    def finish(self, history: dict, seconds: float, updates: int) -> dict:
        return {
            "epochs": self.epoch,
            "steps": self.step,
            "train_frames": len(self.train),
            "val_frames": len(self.val) if self.val is not None else 0,
            "final_train_loss": history["loss"][-1][1] if history["loss"] else None,
            "final": history["val"][-1] if history["val"] else {},
            "best_val": self.best,
            "train_seconds": seconds,
            "images_per_s": self.images / seconds if seconds > 0 and self.images else None,
            "world_size": self.world.size,
        }


def _load(cfg: BCTrainConfig) -> tuple[Frames, Frames | None, dict]:
    """The training frames, the validation frames (the last ``val_demos`` demos; None
    without) and the dataset's attributes."""
    with Dataset(cfg.data) as ds:
        n, attrs = len(ds), ds.attrs
    if attrs["action_space"] == "discrete" and cfg.loss != "l2":
        raise EilError(
            f"loss {cfg.loss!r} is for continuous actions; {cfg.data} has discrete ones "
            "(trained with cross-entropy)"
        )
    refusal = mirror_refusal(cfg.data, attrs) if cfg.mirror else None
    if refusal is not None:
        raise EilError(refusal)
    k = min(cfg.val_demos, n - 1)
    selection = None
    if cfg.selection is not None:
        selection = load_selection(cfg.selection, cfg.data)
    train = load_frames(cfg.data, list(range(n - k)), selection)
    val = load_frames(cfg.data, list(range(n - k, n)), selection) if k > 0 else None
    return train, val, attrs


def mirror_refusal(data: Path, attrs: dict) -> str | None:
    """Why the demos at ``data`` (their ``attrs``) may not be mirrored, in one line, or None:
    their recorded task config must declare its scene mirror-symmetric, and its camera must
    stand in the robot's xz plane, level. Demos that record no task config (a real camera's)
    declare nothing, so they are refused."""
    task = (attrs.get("config") or {}).get("task") or {}
    if not task.get("mirror_symmetric", False):
        return (
            f"{data}: mirror needs demos of a task whose scene is symmetric about the robot's "
            f"xz plane (mirror_symmetric: true in its task config); {task.get('name', 'this')} "
            "is not declared so"
        )
    cam = task.get("camera") or {}
    off = [v[1] for v in (cam.get("eye"), cam.get("target")) if v is not None]
    if any(abs(y) > 1e-9 for y in off) or tuple(cam.get("up", (0, 0, 1))) != (0, 0, 1):
        return (
            f"{data}: mirror needs a camera in the robot's xz plane, level (y = 0, up +z); "
            f"this one has eye {cam.get('eye')}, target {cam.get('target')}, up {cam.get('up')}"
        )
    return None


def _meta(cfg: BCTrainConfig, attrs: dict, train_frames: int) -> dict:
    """What a policy checkpoint says of its data, besides the weights."""
    return {
        "data": {"path": str(cfg.data), "sha256": checksum(cfg.data), "task": attrs.get("task")},
        "selection": str(cfg.selection) if cfg.selection else None,
        "task": attrs.get("task"),
        # the sim camera the demos were filmed with (None: not recorded, or a real camera)
        "camera": ((attrs.get("config") or {}).get("task") or {}).get("camera"),
        "step_m": float(attrs["step_m"]),
        "train_frames": train_frames,
    }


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
        callback=None if on_batch is None else lambda t, value: on_batch(*t.position, value),
        given=given,
    )
