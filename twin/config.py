"""The twin's configuration: typed, validated, loaded from TOML.

``twin/configs/default.toml`` holds the defaults (the paper's case study). A
user config overlays it: tables merge key by key, a given ``[[operators]]`` list
replaces the default list. Every mistake (an unknown key, a wrong type, a
negative time, an empty operator list) is a one-line :class:`TwinError` that
names the file and the key.
"""

from __future__ import annotations

import dataclasses
import tomllib
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import tomli_w

from twin.errors import TwinError

__all__ = [
    "WEEKDAYS",
    "SHIFTS",
    "Operator",
    "LineConfig",
    "RobotConfig",
    "RecoveryFatigue",
    "HumanConfig",
    "FeedbackConfig",
    "RLConfig",
    "DQNConfig",
    "TwinConfig",
    "load_config",
    "config_to_toml",
    "DEFAULT_CONFIG",
]

WEEKDAYS = ("mon", "tue", "wed", "thu", "fri")
SHIFTS = ("am", "midday", "pm")
DEFAULT_CONFIG = Path(__file__).parent / "configs" / "default.toml"


def _positive(**extra: Any) -> dict:
    return {"gt": 0.0, **extra}


@dataclass(frozen=True)
class Operator:
    """One human operator's profile (paper eq. 4, Table 2)."""

    id: int = field(metadata={"min": 0})
    """Operator number, as the shift order names it (1-9)."""
    name: str = ""
    """A label, e.g. "experienced"."""
    base_ct_s: float = field(default=45.0, metadata=_positive())
    """Base cycle time CT_n [s]."""
    fatigue_end: float = field(default=1.0, metadata=_positive())
    """Fatigue modifier at the end of a shift (1.0 = no fatigue)."""
    shift_modifiers: tuple[float, ...] = field(default=(1.0, 1.0, 1.0), metadata={"len": 3, "gt": 0.0})
    """SM_n for the AM, midday and PM shifts."""
    weekday_modifiers: tuple[float, ...] = field(
        default=(1.0,) * 5, metadata={"len": 5, "gt": 0.0}
    )
    """WM_n for Monday..Friday."""


@dataclass(frozen=True)
class LineConfig:
    buffer_capacity: int = field(default=10, metadata={"min": 1})
    """Products the buffer holds (paper: 10)."""
    target_per_hour: float = field(default=72.0, metadata=_positive())
    """Demand [products/h]; TCT = time left in the shift / products still needed."""
    shift_hours: float = field(default=8.0, metadata=_positive())
    """Length of each of the day's three shifts [h]."""
    start_weekday: str = field(default="mon", metadata={"choices": WEEKDAYS})
    """Weekday of the first simulated day."""
    shift_order: str = field(default="123", metadata={"shift_order": True})
    """Operators of the AM, midday and PM shifts in the first week."""
    day_start_hour: float = field(default=6.0, metadata={"min": 0.0, "max": 24.0})
    """Wall-clock hour at which the AM shift starts; maps ISO timestamps of real logs to shifts."""


@dataclass(frozen=True)
class RobotConfig:
    speed_min: float = field(default=0.5, metadata=_positive())
    """Slowest speed factor a controller may choose."""
    speed_max: float = field(default=1.5, metadata=_positive())
    """Fastest speed factor a controller may choose."""
    initial_speed: float = field(default=1.0, metadata=_positive())
    """Speed factor of the first cycle."""
    time_scale: float = field(default=1.489, metadata=_positive())
    """Nominal motion-time scale of the routine (MotionParams.time_scale)."""
    cure_s: float = field(default=12.0, metadata={"min": 0.0})
    """Cure delay [s]."""


@dataclass(frozen=True)
class RecoveryFatigue:
    fatigue_rate_per_h: float = field(default=0.25, metadata=_positive())
    """lambda [1/h] of Jaber & Neumann (2010): F rises as 1 - exp(-lambda t) at work."""
    recovery_rate_per_h: float = field(default=1.5, metadata={"min": 0.0})
    """mu [1/h]: F decays as exp(-mu t) while the operator is starved."""


@dataclass(frozen=True)
class HumanConfig:
    fatigue_model: str = field(default="linear", metadata={"choices": ("linear", "recovery")})
    """"linear" (the paper's ramp over the shift) or "recovery"."""
    variability_cv: float = field(default=0.0, metadata={"min": 0.0})
    """Coefficient of variation of a per-cycle lognormal factor; 0 = deterministic."""
    recovery: RecoveryFatigue = field(default_factory=RecoveryFatigue)


@dataclass(frozen=True)
class FeedbackConfig:
    buffer_target: float = field(default=3.0, metadata={"min": 0.0})
    """Products the feedback controller keeps in the buffer."""
    buffer_gain: float = field(default=0.08, metadata={"min": 0.0})
    """Relative SF correction per product of buffer error."""
    ct_filter: float = field(default=0.3, metadata={"gt": 0.0, "max": 1.0})
    """Weight of the newest human cycle time in the running estimate."""


@dataclass(frozen=True)
class RLConfig:
    """The MDP (paper §3, PAPER.md)."""

    speed_step: float = field(default=0.05, metadata=_positive())
    """SF change of the increase / decrease actions."""
    reward: str = field(default="penalty", metadata={"choices": ("penalty", "weighted", "scaled")})
    """Reward structure: paper eq. 1 (penalty), eq. 2 (weighted) or eq. 3 (scaled)."""
    reward_base: float = field(default=10.0, metadata=_positive())
    """R of the rewards (paper: 10)."""
    w_target: float = field(default=1.0, metadata={"min": 0.0})
    """w1 of eq. 2, on |TCT - CT|."""
    w_collaborator: float = field(default=1.0, metadata={"min": 0.0})
    """w2 of eq. 2, on |CCT - CT|."""
    time_unit_s: float = field(default=50.0, metadata=_positive())
    """Every time in a reward is divided by this [s] (the nominal CT), so that the
    terms are of similar size."""
    episode_days: int = field(default=1, metadata={"min": 1})
    """Working days per episode (paper: one day)."""


@dataclass(frozen=True)
class DQNConfig:
    """The learner; defaults are the paper's where it gives them."""

    hidden: tuple[int, ...] = field(default=(5,), metadata={"gt": 0})
    """Hidden layer sizes (paper: one layer of 5; 10 and 2 x 10 compared)."""
    lr: float = field(default=0.0025, metadata=_positive())
    """Adam learning rate (paper: 0.0025)."""
    gamma: float = field(default=0.7, metadata={"min": 0.0, "max": 1.0})
    """Discount (paper: 0.7; 0.1 and 0.9 compared)."""
    epsilon_start: float = field(default=1.0, metadata={"min": 0.0, "max": 1.0})
    """Exploration rate of the first episode."""
    epsilon_min: float = field(default=0.01, metadata={"min": 0.0, "max": 1.0})
    """Floor of the exploration rate."""
    epsilon_decay: float = field(default=0.99, metadata={"gt": 0.0, "max": 1.0})
    """Per-episode factor of the exploration rate (paper: 0.99)."""
    episodes: int = field(default=500, metadata={"min": 1})
    """Training episodes (paper: 500)."""
    eval_episodes: int = field(default=15, metadata={"min": 1})
    """Evaluation episodes without training (paper: 15)."""
    batch_size: int = field(default=32, metadata={"min": 1})
    """Minibatch per gradient step; one step after each transition (paper)."""
    replay_size: int = field(default=100_000, metadata={"min": 1})
    """Transitions kept in experience replay."""
    target_sync: int = field(default=500, metadata={"min": 1})
    """tau: gradient steps between copies of the online network to the target."""
    double_dqn: bool = False
    """Double DQN targets (option)."""
    huber: bool = False
    """Huber instead of squared TD loss (option)."""
    grad_clip: float = field(default=0.0, metadata={"min": 0.0})
    """Max gradient norm; 0 = no clipping (option)."""
    checkpoint_every: int = field(default=10, metadata={"min": 1})
    """Episodes between checkpoints."""


@dataclass(frozen=True)
class TwinConfig:
    line: LineConfig = field(default_factory=LineConfig)
    robot: RobotConfig = field(default_factory=RobotConfig)
    human: HumanConfig = field(default_factory=HumanConfig)
    feedback: FeedbackConfig = field(default_factory=FeedbackConfig)
    rl: RLConfig = field(default_factory=RLConfig)
    dqn: DQNConfig = field(default_factory=DQNConfig)
    operators: tuple[Operator, ...] = ()

    def operator(self, operator_id: int) -> Operator:
        for op in self.operators:
            if op.id == operator_id:
                return op
        raise TwinError(f"no operator {operator_id} in the config; add an [[operators]] entry with id = {operator_id}")


def _fail(source: str, key: str, message: str) -> typing.NoReturn:
    raise TwinError(f"config {source}: {key} {message}")


def _check_number(value: Any, meta: dict, source: str, key: str) -> None:
    if "gt" in meta and not value > meta["gt"]:
        _fail(source, key, f"must be greater than {meta['gt']:g}, got {value}")
    if "min" in meta and value < meta["min"]:
        _fail(source, key, f"must be at least {meta['min']:g}, got {value}")
    if "max" in meta and value > meta["max"]:
        _fail(source, key, f"must be at most {meta['max']:g}, got {value}")


def _convert(tp: Any, value: Any, meta: dict, source: str, key: str) -> Any:
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            _fail(source, key, f"must be a table, got {value!r}")
        return _build(tp, value, source, key + ".")
    origin = typing.get_origin(tp)
    if origin is tuple:
        (item_tp, _) = typing.get_args(tp)
        if not isinstance(value, list):
            _fail(source, key, f"must be a list, got {value!r}")
        if "len" in meta and len(value) != meta["len"]:
            _fail(source, key, f"must have {meta['len']} entries, got {len(value)}")
        item_meta = {k: v for k, v in meta.items() if k != "len"}
        return tuple(_convert(item_tp, v, item_meta, source, f"{key}[{i}]") for i, v in enumerate(value))
    if tp is bool:
        if not isinstance(value, bool):
            _fail(source, key, f"must be true or false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            _fail(source, key, f"must be an integer, got {value!r}")
        _check_number(value, meta, source, key)
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            _fail(source, key, f"must be a number, got {value!r}")
        value = float(value)
        if value != value or value in (float("inf"), float("-inf")):
            _fail(source, key, f"must be finite, got {value}")
        _check_number(value, meta, source, key)
        return value
    if tp is str:
        if not isinstance(value, str):
            _fail(source, key, f"must be a string, got {value!r}")
        if "choices" in meta and value not in meta["choices"]:
            _fail(source, key, f"must be one of {', '.join(meta['choices'])}, got {value!r}")
        if meta.get("shift_order") and not (len(value) == 3 and value.isdigit()):
            _fail(source, key, f"must be three operator digits such as \"123\", got {value!r}")
        return value
    raise TypeError(f"unsupported config type {tp!r}")  # a bug in this module, not the user's


def _build(cls: type, data: dict, source: str, prefix: str = "") -> Any:
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        _fail(source, prefix + unknown[0], f"is not a known key; known keys here: {', '.join(fields)}")
    kwargs = {}
    for name, f in fields.items():
        if name in data:
            kwargs[name] = _convert(hints[name], data[name], dict(f.metadata), source, prefix + name)
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            _fail(source, prefix + name, "is required")
    return cls(**kwargs)


def _merge(base: dict, overlay: dict) -> dict:
    out = dict(base)
    for key, value in overlay.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _merge(out[key], value)
        else:
            out[key] = value
    return out


def _read_toml(path: Path) -> dict:
    if not path.is_file():
        raise TwinError(f"config file {path} not found; pass an existing TOML file to --config")
    try:
        return tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise TwinError(f"config {path}: not valid TOML ({exc})") from None
    except UnicodeDecodeError:
        raise TwinError(f"config {path}: not a text file; pass a TOML file to --config") from None


def _validate(cfg: TwinConfig, source: str) -> TwinConfig:
    if not cfg.operators:
        _fail(source, "operators", "is empty; give at least one [[operators]] entry")
    ids = [op.id for op in cfg.operators]
    if len(set(ids)) != len(ids):
        _fail(source, "operators", f"has duplicate ids {ids}")
    for digit in cfg.line.shift_order:
        if int(digit) not in ids:
            _fail(source, "line.shift_order", f"names operator {digit}, which has no [[operators]] entry")
    if cfg.robot.speed_min > cfg.robot.speed_max:
        _fail(source, "robot.speed_min", f"({cfg.robot.speed_min}) is above robot.speed_max ({cfg.robot.speed_max})")
    if not cfg.robot.speed_min <= cfg.robot.initial_speed <= cfg.robot.speed_max:
        _fail(source, "robot.initial_speed", "must lie within robot.speed_min .. robot.speed_max")
    if not (0.5 <= cfg.robot.speed_min and cfg.robot.speed_max <= 3.0):
        _fail(source, "robot.speed_min/speed_max", "must lie within the physics range 0.5 .. 3.0")
    return cfg


def load_config(path: str | Path | None = None, overrides: dict | None = None) -> TwinConfig:
    """The default config, overlaid by the TOML file at ``path`` and then by
    ``overrides`` (a nested dict, e.g. from command-line flags)."""
    data = tomllib.loads(DEFAULT_CONFIG.read_text())
    source = str(DEFAULT_CONFIG)
    if path is not None:
        data = _merge(data, _read_toml(Path(path)))
        source = str(path)
    if overrides:
        data = _merge(data, overrides)
    return _validate(_build(TwinConfig, data, source), source)


def config_to_dict(cfg: Any) -> Any:
    if dataclasses.is_dataclass(cfg):
        return {f.name: config_to_dict(getattr(cfg, f.name)) for f in dataclasses.fields(cfg)}
    if isinstance(cfg, tuple):
        return [config_to_dict(v) for v in cfg]
    return cfg


def config_to_toml(cfg: TwinConfig) -> str:
    """The fully resolved config as TOML; loading it gives back ``cfg``."""
    return tomli_w.dumps(config_to_dict(cfg))
