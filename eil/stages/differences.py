"""Where a run's setting differs from the paper's, and why, read from the profile it ran
with: one list of sentences, for the results page (``eil/stages/results.py``), the tables
(``eil/stages/tables.py``) and the report (``eil/stages/report.py``)."""

from __future__ import annotations

from eil.align.uva import PAPER_UVA
from eil.policy.train import BCTrainConfig
from eil.stages.profile import Profile


def _acting_differences(profile: Profile, methods) -> list[str]:
    """How the baselines that act in the sim (RL, RIL-Co) were run, where the table has them."""
    out = []
    if "RL" in methods:
        out.append(
            f"RL: SB3 ({'SAC' if profile.collect.action_space == 'continuous' else 'PPO'}) "
            f"for {profile.rl.steps} environment steps, acting from the low-level state "
            "(gripper, goal, object) with the paper's embedding reward; the paper gives "
            "neither its agent's inputs nor its budget"
        )
    if "RIL-Co" in methods:
        out.append(
            f"RIL-Co: SB3's PPO for {profile.rilco.steps} environment steps, rewarded by "
            "co-pseudo-labelled discriminators on low-level states and actions (RIL-Co's own "
            "code trains ACKTR for 20 million steps; the paper gives no budget), their "
            f"gradient penalty of weight {profile.rilco.grad_penalty:g} (the released code's: 10)"
        )
    return out


def _backbone_difference(what: str, backbone: str, weights) -> list[str]:
    if backbone != "resnet18":
        return [f"{what}: a small conv net, not the paper's ResNet-18 (this profile's CPU budget)"]
    if weights is None:
        return [
            f"{what}: ResNet-18 from random init, not ImageNet weights (none can be "
            "downloaded here)"
        ]
    return []


def reads_action_length(profile: Profile) -> bool:
    """The profile's psi_A keeps a continuous action's length (discrete moves, and an
    encoder that sees no action, have none to keep)."""
    e = profile.embed
    return (
        e.action_norm == "step"
        and e.inputs != "image"
        and profile.collect.action_space == "continuous"
    )


def encoder_differences(profile: Profile, inputs: bool = True) -> list[str]:
    """Where the profile's encoder and UVA differ from the paper's, and why (``inputs``:
    with its encoder inputs, which a table by encoder inputs leaves out)."""
    e = profile.embed
    out = _backbone_difference("encoder", e.backbone, e.backbone_weights)
    if e.aux != "none":
        out.append(
            f"encoder: TCC plus a self-supervised auxiliary ({e.aux}, weight {e.aux_weight:g}; "
            "from recorded proprioception, no labels), which the paper does not have"
        )
    if reads_action_length(profile):
        out.append(
            "encoder: psi_A reads each action as recorded, its length kept (the released "
            "code's unit vectors drop the shrinking step that is these experts' cue to progress)"
        )
    if inputs and e.inputs != "image-action":
        out.append(f"encoder inputs: {e.inputs} (the paper's table rows use image-action)")
    if profile.temporal is not None:
        out.append(
            f"a GRU temporal head ({profile.temporal.inputs}, target "
            f"{profile.temporal.target}) over the frame embeddings, which the paper does not have"
        )
    uva = {
        k: v
        for k, v in profile.align.model_dump().items()
        if k != "seed" and v != getattr(PAPER_UVA, k)
    }
    if uva:
        out.append(
            "UVA options not in the paper: "
            + ", ".join(f"{k} {v}" for k, v in uva.items())
            + " (the paper's: every demo moves every round, no gap or stop rule, no "
            "look-ahead bound, every demo votes)"
        )
    return out


# the random crop's smallest scale in the paper profile, which keeps eil train's default
PAPER_CROP_SCALE = BCTrainConfig.model_fields["crop_scale"].default


def differences(
    profile: Profile, train_seeds: int = 1, methods=(), encoder: bool = True
) -> list[str]:
    """Where this run's setting differs from the paper's, and why, read from its settings
    (and the number of policies it trained per method, which methods it ran, and whether
    it trained an encoder)."""
    p, c = profile.policy, profile.collect
    out = _acting_differences(profile, methods)
    out += encoder_differences(profile) if encoder else []
    out += _backbone_difference("policy", p.backbone, p.backbone_weights)
    paper_bc = (p.optimizer, p.lr, p.batch_size, p.steps, p.epochs) == ("adam", 3e-4, 10, None, 200)
    if not paper_bc:
        length = f"{p.steps} updates" if p.steps is not None else f"{p.epochs} epoch(s)"
        out.append(
            f"policy training: {p.optimizer}, lr {p.lr:g}, batches of {p.batch_size}, {length} "
            "(the paper's released code: adam at a constant 3e-4, batches of 10, 200 epochs)"
        )
    if p.use_state and not p.state_velocity:
        out.append(
            "policy inputs: the image and the gripper's position; the paper optionally gives "
            "position and velocity (velocity lets a clone copy its last action)"
        )
    if p.crop_scale != PAPER_CROP_SCALE:
        out.append(
            f"policy augmentation: random crops of {p.crop_scale:g} to 1 of the image (the "
            f"paper profile's: {PAPER_CROP_SCALE:g})"
        )
    if p.mirror:
        out.append(
            "policy augmentation: mirrored frames too (the scene and camera are symmetric "
            "about the robot's xz plane, so a mirrored demo is another demo), which the paper "
            "does not use"
        )
    if p.chunk > 1:
        acts = (
            "ensembled over time (ACT)"
            if profile.eval.chunks == "ensemble"
            else "acting on each chunk's first action"
        )
        out.append(
            f"policy: chunks of {p.chunk} actions per frame, {acts}, which the paper does not "
            "have (its policy predicts one action)"
        )
    if c.action_space != "continuous":
        out.append(f"action space: {c.action_space} (the paper's sim tasks are continuous)")
    scenes = f"{profile.eval.seeds} evaluation seeds ({profile.eval.episodes} scenes each)"
    if train_seeds == 1:
        out.append(
            f"±: the spread over {scenes} of one trained policy; the paper's is over 3 "
            "training seeds"
        )
    else:
        out.append(
            f"±: the spread over {train_seeds} training seeds of each policy's mean over "
            f"{scenes} (Random: over the evaluation seeds); the paper's is over 3 training seeds"
        )
    return out
