"""The fixed sets of values that an option may take, each written once: the configs type
their fields with these, and the CLI offers exactly these (``eil.cli.choice``). A light
module (no torch), so that ``eil --help`` stays quick.
"""

from __future__ import annotations

from typing import Literal

TaskName = Literal["reach", "push", "stir"]
ActionKind = Literal["continuous", "discrete"]
Device = Literal["auto", "cpu", "cuda"]
Backbone = Literal["conv", "resnet18"]
Render = Literal["fast", "visual"]
CameraName = Literal["realsense", "sim"]
TeleopName = Literal["keyboard", "replay", "script"]
Runtime = Literal["auto", "onnx", "torch"]  # policy inference
# how a chunked policy acts: ACT's temporal ensemble of its chunks, or each chunk's first action
ChunkUse = Literal["ensemble", "first"]
ExportFormat = Literal["robomimic", "lerobot"]  # eil export
Until = Literal["collect", "embed", "align", "policy"]  # where eil run may stop (embed: + temporal)
# the rows eil run can compare (paper Table 1), in table order; by default all but tcn (which
# trains a second encoder), rl and rilco (which act in the sim)
MethodName = Literal["random", "bc", "eil", "oracle", "tcn", "rl", "rilco"]
DEFAULT_METHODS: tuple[MethodName, ...] = ("random", "bc", "eil", "oracle")

EmbedLoss = Literal["tcc", "tcn"]
EncoderInputs = Literal["image", "image-action", "image-action-state"]
AuxName = Literal["progress", "hindsight", "hindsight-next", "remaining", "contact"]
AuxTarget = Literal["none", AuxName]  # an encoder's auxiliary; a temporal head fits an AuxName
AuxReadout = Literal["linear", "embedding"]
# psi_A's continuous input: the direction alone (unit length, the released code) or the
# action as recorded, in units of the action step (its length kept)
ActionNorm = Literal["unit", "step"]
TemporalInputs = Literal["embedding", "embedding-state", "state"]
PolicyLoss = Literal["l2", "huber"]
PolicyOptimizer = Literal["adamw-cosine", "adam"]

AlignMethod = Literal["uva", "nn", "dtw"]
UVAReference = Literal["mean", "median"]
UVANormalize = Literal["none", "demo"]
UVAReturns = Literal["off", "cut", "only"]
