"""Typed configuration: YAML files in ``configs/`` validated by pydantic models.

An unknown key or a wrong type is an ``EilError`` naming the file and the key.
"""

from __future__ import annotations

import copy
import math
from pathlib import Path
from typing import Annotated, Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, create_model, model_validator

from eil import EilError
from eil.choices import ActionKind

CONFIG_DIR = Path(__file__).resolve().parent.parent / "configs"


class Strict(BaseModel):
    # unknown keys and NaN / inf numbers are refused (an option of nan passes every bound)
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


LegSteps = Annotated[int, Field(ge=1, le=100)]


class ExtraneousConfig(Strict):
    """Extraneous segments injected into a demonstration (paper section 4.1.1)."""

    count: int = Field(1, ge=0, le=10)
    # steps of a segment's way out and back: one number, or one per action space (a discrete
    # demo can be much shorter than a continuous one, and its way back takes more moves)
    away_steps: LegSteps | dict[ActionKind, LegSteps] = 8
    back_steps: LegSteps | dict[ActionKind, LegSteps] = 8
    # expert-phase step at which a segment may start, inclusive range
    start: tuple[int, int] = (5, 30)
    min_gap: int = Field(3, ge=0)
    # draw each start within the expert's own steps in the demo's scene (`eil collect` on
    # the sim measures them with a dry run of the expert), so that every segment leaves the
    # task and comes back to it, as the paper's are inserted at random timesteps of a demo
    # (4.1.1). By ``start`` alone, a demo whose expert is done before a drawn start gets the
    # segment at its end instead: 42 % of the extraneous frames of seed 1's discrete Reach
    # demos (about 17 moves, start up to 25) and 15 % of Push's were such tails. The
    # scripted operator of `--teleop script`, which may drive an arm, cannot make a dry run
    # and draws by ``start`` alone
    start_within_task: bool = True

    @model_validator(mode="after")
    def _check(self) -> ExtraneousConfig:
        if self.start[0] < 0 or self.start[0] > self.start[1]:
            raise ValueError(f"extraneous.start must be 0 <= lo <= hi, got {list(self.start)}")
        for key in ("away_steps", "back_steps"):
            value = getattr(self, key)
            if isinstance(value, dict) and set(value) != {"continuous", "discrete"}:
                raise ValueError(
                    f"extraneous.{key} needs both continuous and discrete, got {value}"
                )
        return self

    def legs(self, kind: ActionKind) -> tuple[int, int]:
        """A segment's (away, back) steps in the ``kind`` action space."""
        away, back = self.away_steps, self.back_steps
        return (
            away[kind] if isinstance(away, dict) else away,
            back[kind] if isinstance(back, dict) else back,
        )


class CameraConfig(Strict):
    """The sim camera: where it stands (``eye``), what it looks at, and its lens. The default
    sees the whole table; a task may look closer (``camera:`` in its YAML)."""

    eye: tuple[float, float, float] = (1.05, 0.0, 1.05)
    target: tuple[float, float, float] = (0.48, 0.0, 0.12)
    up: tuple[float, float, float] = (0.0, 0.0, 1.0)
    fov_deg: float = Field(50.0, gt=0, lt=180)
    near: float = Field(0.05, gt=0)
    far: float = Field(3.0, gt=0)


class TaskConfig(Strict):
    """What every task has: episode length, success threshold, action steps, extraneous,
    and the camera that films it."""

    name: str
    episode_steps: int = Field(50, ge=1, le=1000)
    success_threshold_m: float = Field(0.05, gt=0)
    centre: tuple[float, float, float] = (0.5, 0.0, 0.0)
    step_m: dict[ActionKind, float] = {"continuous": 0.05, "discrete": 0.02}
    expert_max_step_m: float = Field(0.03, gt=0)
    extraneous: ExtraneousConfig = ExtraneousConfig()
    camera: CameraConfig = CameraConfig()
    # the scene and the task look the same in a mirror in the robot's xz plane (ranges
    # symmetric in y, no turning sense), so a policy may train on mirrored frames too
    mirror_symmetric: bool = False

    def episode_length(self, factor: float) -> int:
        """The steps of an episode ``factor`` times the task's (evaluation and the baselines
        that act in the sim run theirs this long)."""
        return math.ceil(factor * self.episode_steps)


class GoalTaskConfig(TaskConfig):
    """A task whose success is a distance to a goal under ``success_threshold_m`` (Reach,
    Push)."""

    # "reached": under the threshold at any step within the time limit, as in panda-gym
    # (whose 0.05 m threshold the paper uses: its episodes end there) and the paper's
    # real-robot runs ("reach a success state within the time limit"); "final": under it at
    # the last step (a cube pushed through the goal and on fails). Both are reported.
    success_at: Literal["reached", "final"] = "reached"


class ReachConfig(GoalTaskConfig):
    name: Literal["reach"] = "reach"
    goal_low: tuple[float, float, float] = (-0.15, -0.15, 0.05)
    goal_high: tuple[float, float, float] = (0.15, 0.15, 0.30)
    # Only drawn (success stays at success_threshold_m). In the discrete expert's last (z)
    # moves the gripper is right above or below the goal and hides a sphere of 0.025 m: the
    # discrete Oracle from seed 1's perfect demos succeeds in 83.3 % with that one, 98.7 %
    # with this one; from seed 0's, 97.3 % with either (docs/results.md).
    goal_radius_m: float = Field(0.04, gt=0)
    # A flat disc on the table under the goal (0: none). One 84 px camera cannot tell how
    # far along its ray a floating sphere is; the disc shows where the goal stands on the
    # table, the sphere's height above it gives the rest.
    goal_footprint_radius_m: float = Field(0.02, ge=0)
    arrive_fraction: float = Field(0.85, gt=0, le=1)


class PushConfig(GoalTaskConfig):
    name: Literal["push"] = "push"
    cube_size_m: float = 0.04
    cube_mass_kg: float = 0.5
    friction: float = 1.0
    object_range_m: float = 0.12
    goal_range_m: float = 0.12
    min_object_goal_m: float = 0.08
    push_height_m: float = 0.025
    push_speed_m: float = 0.012
    line_tolerance_m: float = 0.02
    discrete_stop_m: float = 0.04


class StirConfig(TaskConfig):
    name: Literal["stir"] = "stir"
    bowl_radius_m: float = 0.14
    bowl_range_m: float = 0.05
    orbit_radius_m: float = 0.10
    orbit_height_m: float = 0.04
    angular_step_rad: float = 0.07
    entry_tolerance_m: float = 0.02
    min_swept_rad: float = 1.5
    # where on the orbit the stirring starts, uniform in [lo, hi] (radians, 0 = +x)
    start_angle_rad: tuple[float, float] = (-math.pi, math.pi)

    @model_validator(mode="after")
    def _check_start(self) -> StirConfig:
        lo, hi = self.start_angle_rad
        if lo > hi:
            raise ValueError(f"start_angle_rad must be [lo, hi] with lo <= hi, got {[lo, hi]}")
        return self


TASK_CONFIGS: dict[str, type[TaskConfig]] = {
    "reach": ReachConfig,
    "push": PushConfig,
    "stir": StirConfig,
}


def _format_validation(err: ValidationError, source: str) -> str:
    first = err.errors()[0]
    key = ".".join(str(x) for x in first["loc"]) or "<root>"
    if first["type"] == "extra_forbidden":
        return f"{source}: unknown key '{key}'"
    return f"{source}: key '{key}': {first['msg']} (got {first.get('input')!r})"


def dotted(settings: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested settings by dotted key (``{"extraneous": {"start": ...}}`` as
    ``{"extraneous.start": ...}``): where two configurations differ, the key names the one
    setting."""
    out: dict[str, Any] = {}
    for key, value in settings.items():
        if isinstance(value, dict):
            out.update(dotted(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


UNRECORDED = "unrecorded"  # a setting one of two configurations does not hold


def dotted_changes(before: dict[str, Any], now: dict[str, Any]) -> dict[str, tuple[Any, Any]]:
    """The settings of two nested configurations that differ, by dotted key (``dotted``):
    (before, now), ``UNRECORDED`` where one of them lacks the key."""
    before, now = dotted(before), dotted(now)
    return {
        key: (before.get(key, UNRECORDED), now.get(key, UNRECORDED))
        for key in sorted(set(before) | set(now))
        if before.get(key, UNRECORDED) != now.get(key, UNRECORDED)
    }


def validate(model: type[BaseModel], data: dict[str, Any], source: str) -> BaseModel:
    """``model(**data)`` with errors that name ``source`` and the offending key."""
    try:
        return model.model_validate(data)
    except ValidationError as err:
        raise EilError(_format_validation(err, source)) from None


def validate_options(
    model: type[BaseModel], values: dict[str, Any], source: str, **overrides: Any
) -> BaseModel:
    """``validate`` on the entries of ``values`` that are fields of ``model`` (a CLI
    command passes its ``locals()``: its options are named as the config's fields), then
    ``overrides``."""
    picked = {k: v for k, v in values.items() if k in model.model_fields}
    return validate(model, picked | overrides, source)


def settings_of(model: type[BaseModel], *owned: str) -> type[Strict]:
    """The fields of ``model`` less ``owned`` (the ones its caller fills in, such as the
    pipeline's paths), as a model of their own: a profile's section for that stage, typed
    and checked when the profile is read. ``model``'s own validators run when the caller
    builds it."""
    missing = sorted(set(owned) - set(model.model_fields))
    if missing:
        raise TypeError(f"{model.__name__} has no field(s) {missing}")
    fields = {
        name: (info.annotation, copy.copy(info))
        for name, info in model.model_fields.items()
        if name not in owned
    }
    return create_model(f"{model.__name__}Settings", __base__=Strict, **fields)


def read_yaml(path: Path) -> dict[str, Any]:
    """The mapping a YAML config file holds (an empty file: {}), refused with one line
    naming the file when it is not UTF-8 text, not valid YAML, not one mapping at the top
    level, or expands (aliases) to more than ``MAX_YAML_NODES`` nodes."""
    path = Path(path)
    if not path.is_file():
        raise EilError(f"config file not found: {path}")
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as err:
        raise EilError(f"{path}: not a text file (byte {err.start} is not UTF-8)") from None
    try:
        loader = yaml.SafeLoader(text)  # refuses control characters here
        try:
            node = loader.get_single_node()
            if node is not None:
                _check_expansion(node, path)
            data = loader.construct_document(node) if node is not None else None
        finally:
            loader.dispose()
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise EilError(f"{path}: not valid YAML ({err.__class__.__name__}{where})") from None
    except RecursionError:
        raise EilError(f"{path}: nested too deeply to be a config") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise EilError(f"{path}: expected a mapping at the top level, got a {type(data).__name__}")
    return data


# A config's nodes once YAML aliases are expanded: the profiles and tasks have a few
# hundred; 469 bytes of nested aliases ("billion laughs") expand to billions.
MAX_YAML_NODES = 10_000


def _check_expansion(root: yaml.Node, path: Path) -> None:
    """Refuse a document that expands to more than ``MAX_YAML_NODES`` nodes or refers to
    itself, counted on the composed graph (each alias once) without expanding it."""
    size: dict[int, int] = {}  # id(node) -> nodes under it, itself included, expanded
    on_path: set[int] = set()  # the nodes being counted, from the root down
    stack: list[tuple[yaml.Node, bool]] = [(root, False)]
    while stack:
        node, children_done = stack.pop()
        children = _children(node)
        if children_done:
            on_path.discard(id(node))
            size[id(node)] = 1 + sum(size[id(c)] for c in children)
            if size[id(node)] > MAX_YAML_NODES:
                raise EilError(
                    f"{path}: expands to more than {MAX_YAML_NODES} YAML nodes (aliases "
                    "repeating aliases?); a config is far smaller"
                )
        elif id(node) not in size:
            if id(node) in on_path:
                raise EilError(f"{path}: a YAML alias refers to the node it stands in")
            on_path.add(id(node))
            stack.append((node, True))
            stack.extend((c, False) for c in children if id(c) not in size)


def _children(node: yaml.Node) -> list[yaml.Node]:
    if isinstance(node, yaml.SequenceNode):
        return list(node.value)
    if isinstance(node, yaml.MappingNode):
        return [n for pair in node.value for n in pair]
    return []


def load_task_config(name: str, path: Path | None = None) -> TaskConfig:
    """The task's config from ``path`` or ``configs/tasks/<name>.yaml``."""
    if name not in TASK_CONFIGS:
        raise EilError(f"unknown task {name!r} (choose from {', '.join(TASK_CONFIGS)})")
    if path is None:
        path = CONFIG_DIR / "tasks" / f"{name}.yaml"
        data = read_yaml(path) if path.is_file() else {}
    else:
        data = read_yaml(path)
    data.setdefault("name", name)
    return validate(TASK_CONFIGS[name], data, str(path))
