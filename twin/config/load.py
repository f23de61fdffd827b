"""Loading the config: TOML files overlaid on the defaults, every value checked where it enters.

A user config overlays ``twin/configs/default.toml``: tables merge key by key, a given
``[[operators]]`` list replaces the default list, and a file may ``extends = "other.toml"``.
Every mistake (an unknown key, a wrong type, a negative time, an empty operator list) is
a one-line :class:`TwinError` that names the file and the key, or the flag that set it.
"""

from __future__ import annotations

import dataclasses
import tomllib
import typing
from pathlib import Path
from typing import Any

import tomli_w

from twin.config.schema import DEFAULT_CONFIG, MAX_ACTIONS, LineConfig, TwinConfig
from twin.errors import TwinError
from twin.motion.params import CELL_SF_MAX, CELL_SF_MIN

__all__ = ["Source", "load_config", "config_from_dict", "config_to_dict", "config_to_toml", "check_fits_cell",
           "RETIRED_KEYS", "MAX_EXTENDS", "MAX_CONFIG_BYTES"]


class Source:
    """Where config values came from, for error messages: a file, and the
    command-line flags that override some dotted keys (``{"line.target_per_hour":
    "--target-per-hour"}``), so that an error names the flag the user typed."""

    def __init__(self, file: str, flags: dict[str, str] | None = None) -> None:
        self.file = file
        self.flags = dict(flags or {})

    def describe(self, key: str, message: str) -> str:
        flag = self.flags.get(key)
        if flag is None:
            flag = next((f for k, f in self.flags.items() if key.startswith(k + "[")), None)
        if flag is not None:
            return f"{flag} {message}"
        return f"config {self.file}: {key} {message}"


RETIRED_KEYS = {
    "dqn.eval_episodes": "it was never read; `twin evaluate --weeks` sets how long a policy is evaluated",
}
"""Keys that older configs carry, with the reason each went: refused by name, never silently dropped."""


def _fail(source: "Source | str", key: str, message: str) -> typing.NoReturn:
    if isinstance(source, str):
        source = Source(source)
    raise TwinError(source.describe(key, message))


def _check_number(value: Any, meta: dict, source: "Source | str", key: str) -> None:
    if "gt" in meta and not value > meta["gt"]:
        _fail(source, key, f"must be greater than {meta['gt']:g}, got {value}")
    if "lt" in meta and not value < meta["lt"]:
        _fail(source, key, f"must be less than {meta['lt']:g}, got {value}")
    if "min" in meta and value < meta["min"]:
        _fail(source, key, f"must be at least {meta['min']:g}, got {value}")
    if "max" in meta and value > meta["max"]:
        _fail(source, key, f"must be at most {meta['max']:g}, got {value}")


def _convert(tp: Any, value: Any, meta: dict, source: "Source | str", key: str) -> Any:
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            _fail(source, key, f"must be a table, got {value!r}")
        return _build(tp, value, source, key + ".")
    origin = typing.get_origin(tp)
    if origin is dict:
        (key_tp, item_tp) = typing.get_args(tp)
        if not isinstance(value, dict):
            _fail(source, key, f"must be a table such as {{name = value}}, got {value!r}")
        return {k: _convert(item_tp, v, meta, source, f"{key}.{k}") for k, v in value.items()}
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
        if meta.get("shift_order") and not (len(value) == 3 and value.isascii() and value.isdigit()):
            _fail(source, key, f"must be three operator digits such as \"123\", got {value!r}")
        return value
    raise TypeError(f"unsupported config type {tp!r}")  # a bug in this module, not the user's


def _build(cls: type, data: dict, source: "Source | str", prefix: str = "") -> Any:
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - set(fields))
    for key in unknown:
        if prefix + key in RETIRED_KEYS:
            _fail(source, prefix + key, f"is no longer a key ({RETIRED_KEYS[prefix + key]}); delete it")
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


MAX_EXTENDS = 8
"""The longest chain of ``extends`` a config may have."""


def _read_config_file(path: Path, chain: tuple[Path, ...] = ()) -> dict:
    """A config file's table, over the file its top-level ``extends`` names (a path
    relative to this file; that file may extend another, up to :data:`MAX_EXTENDS`)."""
    data = _read_toml(path)
    base = data.pop("extends", None)
    if base is None:
        return data
    if not isinstance(base, str) or not base:
        raise TwinError(f"config {path}: extends must be the path of another TOML config, got {base!r}")
    parent = (path.parent / base).resolve()
    here = chain + (path.resolve(),)
    if parent in here:
        raise TwinError(f"config {path}: extends {base!r}, which extends back to it; break the cycle")
    if len(here) > MAX_EXTENDS:
        raise TwinError(f"config {path}: more than {MAX_EXTENDS} files extend one another; shorten the chain")
    if not parent.is_file():
        raise TwinError(f"config {path}: extends {base!r}, but {parent} is not a file; give a path relative "
                        f"to {path.parent}")
    return _merge(_read_config_file(parent, here), data)


MAX_CONFIG_BYTES = 1024**2
"""Largest config (or ``extends``) file read [bytes]; the shipped ones are a few kB."""


def _read_toml(path: Path) -> dict:
    if not path.is_file():
        if path.exists():
            raise TwinError(f"config {path} is not a file; pass a TOML file to --config")
        raise TwinError(f"config file {path} not found; pass an existing TOML file to --config")
    size = path.stat().st_size
    if size > MAX_CONFIG_BYTES:
        raise TwinError(f"config {path} is {size / 1e6:.1f} MB, more than the {MAX_CONFIG_BYTES // 1024} kB a twin "
                        "config can be; pass a TOML file like twin/configs/default.toml")
    try:
        return tomllib.loads(path.read_text(encoding="utf-8-sig"))
    except tomllib.TOMLDecodeError as exc:
        raise TwinError(f"config {path}: not valid TOML ({exc})") from None
    except UnicodeDecodeError:
        raise TwinError(f"config {path}: not a text file; pass a TOML file to --config") from None
    except RecursionError:
        raise TwinError(f"config {path}: nested too deeply to be a twin config; pass a TOML file like "
                        "twin/configs/default.toml") from None


def _validate(cfg: TwinConfig, source: "Source | str") -> TwinConfig:
    if not cfg.operators:
        _fail(source, "operators", "is empty; give at least one [[operators]] entry")
    ids = [op.id for op in cfg.operators]
    if len(set(ids)) != len(ids):
        _fail(source, "operators", f"has duplicate ids {ids}")
    for digit in cfg.line.shift_order:
        if int(digit) not in ids:
            _fail(source, "line.shift_order", f"names operator {digit}, which has no [[operators]] entry")
    _check_breaks(cfg.line, source)
    if (cfg.line.upstream_mtbf_min > 0) != (cfg.line.upstream_mttr_min > 0):
        _fail(source, "line.upstream_mtbf_min", "and line.upstream_mttr_min must both be above 0 (upstream "
              "stoppages) or both 0 (none)")
    if cfg.robot.speed_min > cfg.robot.speed_max:
        _fail(source, "robot.speed_min", f"({cfg.robot.speed_min}) is above robot.speed_max ({cfg.robot.speed_max})")
    if not cfg.robot.speed_min <= cfg.robot.initial_speed <= cfg.robot.speed_max:
        _fail(source, "robot.initial_speed", "must lie within robot.speed_min .. robot.speed_max")
    if not (CELL_SF_MIN <= cfg.robot.speed_min and cfg.robot.speed_max <= CELL_SF_MAX):
        _fail(source, "robot.speed_min/speed_max",
              f"must lie within the cell's physical range {CELL_SF_MIN:g} .. {CELL_SF_MAX:g}")
    m = cfg.human.motion
    shares = (m.reach_share, m.take_share, m.work_share, m.put_share, m.return_share)
    if abs(sum(shares) - 1.0) > 1e-6:
        _fail(source, "human.motion", f"shares must add up to 1, got {sum(shares):.6g} "
              f"({' + '.join(f'{x:g}' for x in shares)})")
    if not 2 <= len(cfg.rl.buffer_targets) <= MAX_ACTIONS:
        _fail(source, "rl.buffer_targets", f"has {len(cfg.rl.buffer_targets)} entries; give 2 to {MAX_ACTIONS} "
              "buffer targets, one per action")
    if cfg.dqn.batch_size > cfg.dqn.replay_size:
        _fail(source, "dqn.batch_size", f"({cfg.dqn.batch_size}) is larger than dqn.replay_size "
              f"({cfg.dqn.replay_size}); no minibatch could ever be drawn")
    check_fits_cell(cfg, source)
    return cfg


def _check_breaks(line: LineConfig, source: "Source | str") -> None:
    starts, minutes = line.break_starts_h, line.break_minutes
    if len(starts) != len(minutes):
        _fail(source, "line.break_minutes", f"has {len(minutes)} entries for {len(starts)} line.break_starts_h; "
              "give one length per break")
    end_prev = 0.0
    for k, (start, length) in enumerate(zip(starts, minutes)):
        if start < end_prev:
            _fail(source, f"line.break_starts_h[{k}]", f"({start:g} h) starts before the break before it ends "
                  f"({end_prev:g} h); give the breaks in order, apart")
        end_prev = start + length / 60.0
        if end_prev > line.shift_hours:
            _fail(source, f"line.break_starts_h[{k}]", f"({start:g} h + {length:g} min) ends after the "
                  f"{line.shift_hours:g} h shift; every break lies within its shift")


def check_fits_cell(cfg: TwinConfig, source: "Source | str" = "", buffer_slots: int | None = None) -> None:
    """Refuse a config that describes a cell the MJCF cannot be.

    ``buffer_slots`` is the number of buffer slot sites of the cell model in use
    (default: the twin's cell, :data:`twin.cell.names.BUFFER_SLOTS`, which
    :func:`twin.cell.load.load_cell_model` requires of every MJCF).
    """
    from twin.cell.names import BUFFER_SLOTS

    slots = BUFFER_SLOTS if buffer_slots is None else buffer_slots
    if cfg.line.buffer_capacity > slots:
        _fail(source, "line.buffer_capacity", f"({cfg.line.buffer_capacity}) is more than the cell's "
              f"{slots} buffer slots in the MJCF; use at most {slots}")


def load_config(path: str | Path | None = None, overrides: dict | None = None,
                flags: dict[str, str] | None = None) -> TwinConfig:
    """The default config, overlaid by the TOML file at ``path`` and then by
    ``overrides`` (a nested dict, e.g. from command-line flags). A file whose top
    level says ``extends = "other.toml"`` (relative to it) overlays that file, which
    overlays the defaults (twin/configs/realistic_learner.toml extends realistic.toml).

    ``flags`` maps dotted keys of ``overrides`` to the flags that set them, so
    that an error in such a value names the flag rather than a file.
    """
    data = tomllib.loads(DEFAULT_CONFIG.read_text(encoding="utf-8"))
    file = str(DEFAULT_CONFIG)
    if path is not None:
        data = _merge(data, _read_config_file(Path(path)))
        file = str(path)
    if overrides:
        data = _merge(data, overrides)
    given = set(_dotted_keys(overrides or {}))
    source = Source(file, {k: f for k, f in (flags or {}).items() if k in given})
    return _validate(_build(TwinConfig, data, source), source)


def _dotted_keys(tree: dict, prefix: str = ""):
    for key, value in tree.items():
        if isinstance(value, dict):
            yield from _dotted_keys(value, f"{prefix}{key}.")
        else:
            yield prefix + key


def config_from_dict(data: dict, source: str = "<dict>") -> TwinConfig:
    """A validated config from a complete nested dict (as :func:`config_to_dict` gives)."""
    src = Source(source)
    return _validate(_build(TwinConfig, data, src), src)


def config_to_dict(cfg: Any) -> Any:
    if dataclasses.is_dataclass(cfg):
        return {f.name: config_to_dict(getattr(cfg, f.name)) for f in dataclasses.fields(cfg)}
    if isinstance(cfg, dict):
        return {k: config_to_dict(v) for k, v in cfg.items()}
    if isinstance(cfg, tuple):
        return [config_to_dict(v) for v in cfg]
    return cfg


def config_to_toml(cfg: TwinConfig) -> str:
    """The fully resolved config as TOML; loading it gives back ``cfg``."""
    return tomli_w.dumps(config_to_dict(cfg))
