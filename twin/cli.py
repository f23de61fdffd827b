"""The ``twin`` command.

Sub-commands:
  cycle       run N robot cycles in MuJoCo at a speed factor
  simulate    run the line (robot -> buffer -> human) over days of shifts
  train       train the DQN that adapts the robot's speed factor
  evaluate    a policy against the static and feedback baselines
  study       the paper's gamma-reward and grid studies
  render      stills and episode videos (offscreen EGL, HUD, side by side)
  validate    the twin's cycle times against a real line's log
  calibrate   fit the twin to a real line's log
  bench       measure the physics twin's speed against raw mj_step
  build-cell  recompose assets/mjcf/cell.xml from its component files

A user's mistake (a bad speed factor, a missing MJCF) prints one line on stderr
starting with ``twin: error:`` and exits with status 2; never a traceback.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import sys
import time
import typing
from pathlib import Path

from twin.errors import TwinError

__all__ = ["main"]


class _Parser(argparse.ArgumentParser):
    """argparse whose usage errors are one line in the twin's form, exit status 2."""

    def error(self, message: str) -> typing.NoReturn:
        print(f"twin: error: {' '.join(message.split())} (see `{self.prog} --help`)", file=sys.stderr)
        raise SystemExit(2)


_INTEGER = re.compile(r"[+-]?[0-9]+")
_DECIMAL = re.compile(r"[+-]?([0-9]+\.?[0-9]*|\.[0-9]+)([eE][+-]?[0-9]+)?")
"""What a number on the command line may look like: ASCII digits, no ``_``, no hex."""


def _integer(lo: int, hi: int) -> typing.Callable[[str], int]:
    """An argparse type: a plain ASCII integer in [lo, hi]."""

    def parse(text: str) -> int:
        t = text.strip()
        if not _INTEGER.fullmatch(t) or not lo <= int(t) <= hi:
            raise argparse.ArgumentTypeError(f"must be an integer from {lo} to {hi}, got {text!r}")
        return int(t)

    return parse


def _number(lo: float, hi: float, lo_open: bool = False) -> typing.Callable[[str], float]:
    """An argparse type: a finite number in [lo, hi] (or (lo, hi] with ``lo_open``)."""

    def parse(text: str) -> float:
        t = text.strip()
        v = float(t) if _DECIMAL.fullmatch(t) else math.nan
        if not math.isfinite(v) or v > hi or v < lo or (lo_open and v == lo):
            interval = f"{'above' if lo_open else 'from'} {lo:g} {'and at most' if lo_open else 'to'} {hi:g}"
            raise argparse.ArgumentTypeError(f"must be a finite number {interval}, got {text!r}")
        return v

    return parse


def _speed_factor(text: str) -> float:
    """An argparse type: a speed factor within the cell's physical range."""
    from twin.motion.params import MotionParams, check_speed_factor

    t = text.strip()
    try:
        if not _DECIMAL.fullmatch(t):
            raise TwinError(f"speed factor must be a number, got {text!r}")
        return check_speed_factor(t, MotionParams())
    except TwinError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _shift_order(text: str) -> str:
    if not (len(text) == 3 and text.isascii() and text.isdigit()):
        raise argparse.ArgumentTypeError(f"must be three operator digits 0-9 such as 123, got {text!r}")
    return text


def _seed_arg(p: argparse.ArgumentParser, what: str) -> None:
    from twin.config import SEED_MAX

    p.add_argument("--seed", type=_integer(0, SEED_MAX), default=0,
                   help=f"seed of {what} (0 to 2^32-1; default 0)")


def _seed_list(text: str) -> list[int]:
    """An argparse type: comma-separated seeds such as 0,1,2, each once."""
    from twin.config import SEED_MAX

    parse = _integer(0, SEED_MAX)
    seeds = [parse(part) for part in text.split(",")] if text.strip() else []
    if not seeds:
        raise argparse.ArgumentTypeError(f"must be seeds separated by commas such as 0,1,2, got {text!r}")
    if len(set(seeds)) != len(seeds):
        raise argparse.ArgumentTypeError(f"repeats a seed: {text!r}; give each seed once")
    return seeds


def _policy_list(text: str) -> list[str]:
    """An argparse type: policies separated by commas, each once."""
    names = [part.strip() for part in text.split(",")]
    if not all(names):
        raise argparse.ArgumentTypeError(f"must be policies separated by commas such as static,feedback,"
                                         f"policies/dqn, got {text!r}")
    if len(set(names)) != len(names):
        raise argparse.ArgumentTypeError(f"names a policy twice: {text!r}; give each once")
    return names


def _ray_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--ray-address", default=None,
                   help="run the parallel work on the Ray cluster at this address (host:port, ray://host:port "
                        "or auto); default: $RAY_ADDRESS, else a local Ray on this machine's cores")


def _use_cluster(args: argparse.Namespace) -> None:
    from twin.parallel import use_cluster

    use_cluster(getattr(args, "ray_address", None))


def _cell_xml() -> Path:
    from twin.cell.compose import CELL_XML

    return CELL_XML


def _cmd_cycle(args: argparse.Namespace) -> int:
    import numpy as np

    from twin.cell.names import BUFFER_SLOTS
    from twin.config import load_config
    from twin.io import check_output_file
    from twin.robot.backends import motion_params
    from twin.robot.physics import PhysicsCell
    from twin.robot.quality import DEFECT_CLASSES

    plot_path = check_output_file(args.plot, "--plot", (".png",)) if args.plot else None
    if plot_path and not args.speeds:
        raise TwinError("--plot draws a sweep; give the speed factors with --speeds, e.g. --speeds 0.5,1,1.5")
    overrides = {"safety": {"mode": args.safety}} if args.safety else None
    cfg = load_config(args.config, overrides, flags={"safety.mode": "--safety"})
    if args.with_operator:
        return _cycle_with_operator(args, cfg)
    speeds = args.speeds or [args.speed]  # each checked against the cell's range by the argument's type
    cell = PhysicsCell(args.mjcf or _cell_xml(), motion_params(cfg), energy=cfg.energy, process=cfg.process)
    t0 = time.perf_counter()
    sweep = []
    for sf in speeds:
        rng = np.random.default_rng(args.seed)
        reports = []
        for k in range(args.cycles):
            report = cell.run_cycle(sf, rng, k % BUFFER_SLOTS)
            reports.append(report)
            # No human in the loop: the buffer is emptied between cycles.
            cell.clear_buffer()
            if not args.json and not args.speeds:
                ops = ", ".join(f"{op.name} {op.duration_s:.2f} s {op.energy_j:.0f} J" for op in report.operations)
                outcome = (f"delivered to slot {report.slot}" if report.delivered
                           else f"SCRAPPED [{', '.join(report.defects)}] ({report.fault})")
                print(f"cycle {k + 1}: {report.cycle_time_s:.2f} s, {report.energy_j:.0f} J  [{ops}]  {outcome}")
        defects = {c: sum(c in r.defects for r in reports) for c in DEFECT_CLASSES}
        sweep.append({
            "speed_factor": sf,
            "cycles": [r.to_json() for r in reports],
            "mean_cycle_time_s": float(np.mean([r.cycle_time_s for r in reports])),
            "mean_energy_j": float(np.mean([r.energy_j for r in reports])),
            "defect_rate": sum(r.scrapped for r in reports) / len(reports),
            "defects": defects,
        })
    wall = time.perf_counter() - t0
    sim = cell.time_s
    run = {"sim_time_s": sim, "physics_steps": cell.physics_steps, "wall_s": wall,
           "realtime_factor": sim / wall if wall > 0 else float("inf")}
    out = {**sweep[0], **run} if not args.speeds else {"config": args.config or "default", "speeds": sweep, **run}
    if plot_path:
        from twin.robot.plots import plot_consequences

        plot_consequences(sweep, plot_path, args.config or "twin/configs/default.toml")
    if args.json:
        print(json.dumps(out))
        return 0
    if args.speeds:
        print(f"{'SF':>5} {'CT s':>7} {'energy J':>9} {'Wh':>6} {'mean W':>7} {'defect rate':>11}  defects")
        for row in sweep:
            counts = ", ".join(f"{c} {n}" for c, n in row["defects"].items() if n) or "-"
            print(f"{row['speed_factor']:>5.2f} {row['mean_cycle_time_s']:>7.2f} {row['mean_energy_j']:>9.0f} "
                  f"{row['mean_energy_j'] / 3600:>6.3f} {row['mean_energy_j'] / row['mean_cycle_time_s']:>7.1f} "
                  f"{row['defect_rate']:>11.2f}  {counts}")
    else:
        row = sweep[0]
        delivered = sum(c["delivered"] for c in row["cycles"])
        print(
            f"{args.cycles} cycles at SF {row['speed_factor']}: mean cycle time {row['mean_cycle_time_s']:.2f} s, "
            f"mean energy {row['mean_energy_j']:.0f} J ({row['mean_energy_j'] / row['mean_cycle_time_s']:.1f} W), "
            f"{delivered} delivered, {args.cycles - delivered} scrapped"
        )
    if plot_path:
        print(f"wrote {plot_path}")
    print(f"{run['physics_steps']} physics steps, {sim:.1f} s simulated in {wall:.2f} s wall "
          f"({run['realtime_factor']:.0f}x real time)", file=sys.stderr if args.json else sys.stdout)
    return 0


def _cycle_with_operator(args: argparse.Namespace, cfg) -> int:
    """``twin cycle --with-operator``: the robot's cycles on the line beside an operator who
    works through eq. 4 cycles (the first shift's), so that places and takes overlap as on
    the line; each cycle reports the safety function's slowdown, stops and separation."""
    import numpy as np

    from twin.line import Line
    from twin.robot.backends import PhysicsBackend, cycle_table

    if args.speeds or args.plot:
        raise TwinError("--with-operator runs one speed; use --speed, not --speeds or --plot")
    if cfg.safety.mode == "off":
        raise TwinError("--with-operator shows the safety function; choose one with --safety ssm or "
                        "--safety reduced_zone (the config's [safety] mode is off)")
    mjcf = Path(args.mjcf or _cell_xml())
    backend = PhysicsBackend(cfg, mjcf, table=cycle_table(cfg, mjcf, progress=_progress_message))
    line = Line(cfg, backend, np.random.default_rng(args.seed), days=1, trace=False)
    t0 = time.perf_counter()
    reports = []
    while len(reports) < args.cycles and not line.done:
        line.step(args.speed)
        if backend.last_report is not None and not line.done:
            reports.append(backend.last_report)
    wall = time.perf_counter() - t0
    cycles = [r.to_json() for r in reports]
    seps = [c["min_separation_m"] for c in cycles if c["min_separation_m"] is not None]
    out = {
        "speed_factor": args.speed, "safety_mode": cfg.safety.mode, "cycles": cycles,
        "mean_cycle_time_s": float(np.mean([r.cycle_time_s for r in reports])),
        "safety_slowdown_s": float(sum(c["safety_slowdown_s"] for c in cycles)),
        "protective_stops": int(sum(c["protective_stops"] for c in cycles)),
        "min_separation_m": min(seps) if seps else None,
        "sim_time_s": backend.cell.time_s, "wall_s": wall,
    }
    if args.json:
        print(json.dumps(out))
        return 0
    for k, c in enumerate(cycles, 1):
        sep = "-" if c["min_separation_m"] is None else f"{c['min_separation_m']:.3f} m"
        print(f"cycle {k}: {c['cycle_time_s']:.2f} s, slowed {c['safety_slowdown_s']:.2f} s, "
              f"{c['protective_stops']} stops, min separation {sep}")
    print(f"{len(cycles)} cycles at SF {args.speed} beside the operator ({cfg.safety.mode}): mean cycle time "
          f"{out['mean_cycle_time_s']:.2f} s, {out['safety_slowdown_s']:.1f} s lost, {out['protective_stops']} stops")
    return 0


def _speed_list(text: str) -> list[float]:
    """A comma-separated list of speed factors, each as ``--speed`` takes it."""
    items = text.split(",")
    if not all(item.strip() for item in items):
        raise argparse.ArgumentTypeError(f"must be speed factors separated by commas, e.g. 0.5,1,1.5; got {text!r}")
    return [_speed_factor(item.strip()) for item in items]


def _add_cycle(sub) -> None:
    p = sub.add_parser("cycle", help="run N robot cycles in MuJoCo")
    from twin.motion.params import CELL_SF_MAX, CELL_SF_MIN

    p.add_argument("--speed", type=_speed_factor, default=1.0,
                   help=f"speed factor SF, dimensionless ({CELL_SF_MIN:g} to {CELL_SF_MAX:g}; default 1.0)")
    p.add_argument("--speeds", type=_speed_list, default=None,
                   help="a sweep instead: comma-separated speed factors, --cycles each, one table row each")
    p.add_argument("--cycles", type=_integer(1, 10_000), default=1, help="number of cycles (1 to 10000; default 1)")
    _seed_arg(p, "the infeed pose jitter")
    p.add_argument("--config", default=None, help="TOML config overlaying the defaults (energy model, process window)")
    p.add_argument("--mjcf", default=None, help="cell scene, an MJCF file (default assets/mjcf/cell.xml)")
    p.add_argument("--plot", default=None, help="with --speeds: write CT, energy and defect rate over SF to this PNG")
    p.add_argument("--with-operator", action="store_true",
                   help="run the cycles on the line beside an operator working through eq. 4 cycles, with the "
                        "safety function on (--safety)")
    p.add_argument("--safety", default=None, choices=("ssm", "reduced_zone", "off"),
                   help="safety mode, overriding the config's [safety] mode")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(func=_cmd_cycle)


_LINE_FLAGS = {"line.start_weekday": "--start-weekday", "line.shift_order": "--shift-order",
               "line.target_per_hour": "--target-per-hour"}
"""Config keys that line flags override, so that errors name the flag."""


def _line_overrides(args: argparse.Namespace) -> dict:
    line = {}
    for key, flag in _LINE_FLAGS.items():
        value = getattr(args, flag.removeprefix("--").replace("-", "_"), None)
        if value is not None:
            line[key.removeprefix("line.")] = value
    return {"line": line} if line else {}


def _add_line_flags(p: argparse.ArgumentParser, target_default: str = "the config's, 72") -> None:
    from twin.config import WEEKDAYS

    p.add_argument("--start-weekday", default=None, choices=WEEKDAYS,
                   help="weekday of the first simulated day (default from the config: mon)")
    p.add_argument("--shift-order", type=_shift_order, default=None,
                   help="operators of the AM, midday and PM shifts in the first week, e.g. 123")
    p.add_argument("--target-per-hour", type=_number(0.0, 3600.0, lo_open=True), default=None,
                   help=f"demand [products/h] (above 0, at most 3600; default {target_default})")


def _progress_message(msg: str) -> None:
    print(f"twin: {msg}", file=sys.stderr)


def _cmd_simulate(args: argparse.Namespace) -> int:
    import numpy as np

    from twin.config import load_config
    from twin.control.registry import make_controller
    from twin.io import check_output_file
    from twin.line import Line, line_report, write_trace
    from twin.robot.backends import cycle_table, make_backend

    trace_path = check_output_file(args.trace, "--trace", (".csv",)) if args.trace else None
    overrides = _line_overrides(args)
    if args.safety:
        overrides["safety"] = {"mode": args.safety}
    cfg = load_config(args.config, overrides, flags={**_LINE_FLAGS, "safety.mode": "--safety"})
    mjcf = Path(args.mjcf or _cell_xml())
    table = cycle_table(cfg, mjcf, progress=_progress_message)
    backend = make_backend(args.backend, cfg, mjcf, table=table, progress=_progress_message)
    controller = make_controller(args.policy, cfg, table)
    line = Line(cfg, backend, np.random.default_rng(args.seed), days=args.days, trace=bool(args.trace))
    t0 = time.perf_counter()
    line.run(controller, progress=True)
    wall = time.perf_counter() - t0
    report = line_report(line)
    out = {"policy": args.policy, "backend": args.backend, **report, "wall_s": wall}
    if trace_path:
        write_trace(trace_path, line.trace)
    if args.json:
        print(json.dumps(out))
        return 0
    from twin.line.report import print_simulation

    print_simulation(out, args.days, args.seed)
    return 0


def _add_simulate(sub) -> None:
    from twin.robot.backends import BACKENDS

    p = sub.add_parser("simulate", help="run the line: robot -> buffer -> human")
    p.add_argument("--policy", default="static", help="static, feedback, or the path of a trained policy")
    p.add_argument("--backend", default="calibrated", choices=BACKENDS, help="robot backend (default calibrated)")
    p.add_argument("--days", type=_integer(1, 260), default=1,
                   help="working days, 1 to 260; day 6 is the next Monday (default 1)")
    _add_line_flags(p)
    p.add_argument("--config", default=None, help="TOML config overlaying the defaults")
    _seed_arg(p, "the run")
    p.add_argument("--trace", default=None, help="write one CSV row per completed station cycle to this .csv file")
    p.add_argument("--mjcf", default=None, help="cell scene, an MJCF file (default assets/mjcf/cell.xml)")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("--safety", default=None, choices=("ssm", "reduced_zone", "off"),
                   help="safety mode near the operator, overriding the config's [safety] mode (default off)")
    _ray_arg(p)
    p.set_defaults(func=_cmd_simulate)


def _cmd_train(args: argparse.Namespace) -> int:
    from twin.config import load_config
    from twin.experiments.train import train

    overrides = {"dqn": {"episodes": args.episodes}} if args.episodes is not None else None
    cfg = load_config(args.config, overrides, flags={"dqn.episodes": "--episodes"})
    out = Path(args.out)
    if args.seeds is not None:
        from twin.experiments.multiseed import train_seeds

        if args.envs != 1:
            raise TwinError("--seeds trains its runs in parallel already; leave --envs out with --seeds")
        summary = train_seeds(cfg, out, args.seeds, backend_name=args.backend, episodes=args.episodes,
                              resume=args.resume, force=args.force, message=_progress_message)
        print(f"trained seeds {','.join(map(str, args.seeds))} into {out}/seed_<n>; summary in {summary}")
        return 0
    result = train(cfg, out, backend_name=args.backend, seed=args.seed, resume=args.resume, force=args.force,
                   envs=args.envs)
    last = result.rows[-1]
    print(f"trained {len(result.rows)} episodes into {out} ({result.steps} steps this run, "
          f"{result.wall_s:.1f} s wall, {result.steps / max(result.wall_s, 1e-9):.0f} steps/s); last episode: "
          f"score {last['score']:.1f}, {last['products']} products, "
          f"idle {last['robot_idle_s'] + last['human_idle_s']:.0f} s")
    return 0


def _add_train(sub) -> None:
    from twin.robot.backends import BACKENDS

    p = sub.add_parser("train", help="train the DQN that adapts the speed factor")
    p.add_argument("--config", default=None, help="TOML config overlaying the defaults")
    p.add_argument("--episodes", type=_integer(1, 1_000_000), default=None,
                   help="training episodes of one simulated day each (default: the config's, 500)")
    p.add_argument("--backend", default="calibrated", choices=BACKENDS, help="robot backend (default calibrated)")
    p.add_argument("--out", default="runs/dqn", help="run directory (default runs/dqn)")
    p.add_argument("--resume", action="store_true",
                   help="continue the run in --out from its last checkpoint (also to extend a finished run)")
    p.add_argument("--force", action="store_true",
                   help="start afresh in an --out that holds a run or a policy, replacing its files")
    seeding = p.add_mutually_exclusive_group()
    _seed_arg(seeding, "the training run")
    seeding.add_argument("--seeds", type=_seed_list, default=None,
                         help="train one run per seed in parallel on Ray, e.g. 0,1,2,3,4, into --out/seed_<n>/ "
                              "with --out/summary.csv")
    p.add_argument("--envs", type=_integer(1, 64), default=1,
                   help="environment copies feeding the one learner, more than 1 as Ray workers (e.g. with "
                        "--backend physics, one MuJoCo cell per core; default 1)")
    _ray_arg(p)
    p.set_defaults(func=_cmd_train)


def _cmd_evaluate(args: argparse.Namespace) -> int:
    from twin.config import load_config
    from twin.io import check_output_dir
    from twin.experiments.evaluate import evaluate, plot_evaluation
    from twin.robot.backends import cycle_table, make_backend

    plots = check_output_dir(args.plots, "--plots", create=False) if args.plots else None
    overrides = {"line": {"target_per_hour": args.target_per_hour}} if args.target_per_hour is not None else None
    cfg = load_config(args.config, overrides, flags=_LINE_FLAGS)
    table = cycle_table(cfg, progress=_progress_message)
    backend = make_backend(args.backend, cfg, table=table, progress=_progress_message)
    if args.seeds is not None:
        from twin.experiments.evaluate import evaluate_seeds, plot_seeds, print_evaluation_seeds

        result = evaluate_seeds(cfg, args.backend, args.policy, seeds=args.seeds, weeks=args.weeks,
                                first_seed=args.seed)
        if plots:
            from twin.experiments.evaluate import plot_day

            plot_seeds(result, plots)
            plot_day(cfg, args.backend, args.policy, plots, seed=args.seed)
        if args.json:
            print(json.dumps(result))
        else:
            print_evaluation_seeds(result)
        return 0
    names = args.policy + [b for b in ("static", "feedback") if b not in args.policy]
    result = evaluate(cfg, backend, names, weeks=args.weeks, seed=args.seed, cycle_times=table)
    if plots:
        plot_evaluation(result, plots)
    if args.json:
        print(json.dumps(result))
        return 0
    from twin.experiments.evaluate import print_evaluation

    print_evaluation(result, cfg.line.target_per_hour, args.weeks, args.backend, args.seed)
    return 0


def _add_evaluate(sub) -> None:
    from twin.robot.backends import BACKENDS

    p = sub.add_parser("evaluate", help="a policy against static and feedback (paper Fig. 7, 9, 10)")
    p.add_argument("--policy", required=True, type=_policy_list,
                   help="static, feedback, or a policy directory; several separated by commas")
    p.add_argument("--weeks", type=_integer(1, 52), default=3, help="weeks of five working days, 1 to 52 (default 3)")
    p.add_argument("--seeds", type=_integer(1, 100), default=None,
                   help="evaluate every --policy (and only those) over this many held-out seeds, from --seed on, "
                        "in parallel on Ray; reports the mean and 95%% interval of cost per good product, good "
                        "products, idle, energy per good product, defects and OEE")
    p.add_argument("--target-per-hour", type=_number(0.0, 3600.0, lo_open=True), default=None,
                   help="demand [products/h] (above 0, at most 3600; default the config's, 72)")
    p.add_argument("--backend", default="calibrated", choices=BACKENDS, help="robot backend (default calibrated)")
    p.add_argument("--config", default=None, help="TOML config overlaying the defaults")
    _seed_arg(p, "the evaluation")
    p.add_argument("--plots", default=None, help="folder for the figures (created if missing)")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    _ray_arg(p)
    p.set_defaults(func=_cmd_evaluate)


def _cmd_study(args: argparse.Namespace) -> int:
    from twin.config import load_config
    from twin.experiments import studies

    out = Path(args.out or f"runs/study-{args.study}")
    cfg = load_config(args.config)
    if args.study == "gamma-reward":
        path = studies.gamma_reward(cfg, out, episodes=args.episodes, seed=args.seed, force=args.force)
    else:
        from twin.robot.backends import make_backend

        backend = make_backend("calibrated", cfg, progress=_progress_message)
        sizes = tuple(args.sizes) if args.sizes else studies.GRID_SIZES
        path = studies.grid(cfg, backend, out, steps=args.steps, seed=args.seed, sizes=sizes, force=args.force)
    print(f"wrote {path} and its figure in {out}")
    return 0


def _add_study(sub) -> None:
    p = sub.add_parser("study", help="the paper's studies: gamma-reward (Fig. 8), grid (Fig. 5)")
    p.add_argument("study", choices=("gamma-reward", "grid"), help="which study")
    p.add_argument("--config", default=None, help="TOML config overlaying the defaults")
    p.add_argument("--out", default=None, help="output folder (default runs/study-<name>)")
    p.add_argument("--episodes", type=_integer(1, 1_000_000), default=None,
                   help="gamma-reward: training episodes per run (default: the config's, 500)")
    p.add_argument("--steps", type=_integer(1, 10_000_000), default=5000,
                   help="grid: gradient steps per network (default 5000)")
    p.add_argument("--sizes", type=_integer(1, 10_000_000), nargs="+", default=None,
                   help="grid: dataset sizes in transitions (default 10000 25000)")
    p.add_argument("--force", action="store_true",
                   help="replace an earlier study's results (and, for gamma-reward, its run folders) in --out")
    _seed_arg(p, "the study")
    _ray_arg(p)
    p.set_defaults(func=_cmd_study)


def _parse_size(text: str) -> tuple[int, int]:
    parts = text.lower().split("x")
    if len(parts) != 2 or not all(v.isascii() and v.isdigit() for v in parts):
        raise TwinError(f"--size must look like 640x480, got {text!r}")
    w, h = (int(v) for v in parts)
    if not (16 <= w <= 4096 and 16 <= h <= 4096):
        raise TwinError(f"--size {text} is out of range; use 16..4096 per side")
    return w, h


def _cmd_render(args: argparse.Namespace) -> int:
    import numpy as np

    from twin.io import check_output_file
    from twin.render.renderer import STILL, OffscreenRenderer, check_camera, save_png

    width, height = _parse_size(args.size or ("1280x720" if args.still else "640x480"))
    if args.bench:
        from twin.render.bench import run_render_bench

        r = run_render_bench(width, height)
        if args.json:
            print(json.dumps(r))
        else:
            for key, value in r.items():
                print(f"{key}: {value:.3f}" if isinstance(value, float) else f"{key}: {value}")
        return 0
    if not args.out:
        raise TwinError("--out is required: the PNG (with --still) or MP4 to write")
    check_camera(args.camera)
    if args.still:
        out = check_output_file(args.out, "--out", (".png",))
        from twin.robot.physics import PhysicsCell

        cell = PhysicsCell()
        rng = np.random.default_rng(args.seed)
        for slot in range(4):
            cell.run_cycle(1.0, rng, slot)
        cell.begin_cycle(1.0, rng)
        renderer = OffscreenRenderer(cell.model, width, height, STILL)
        try:
            img = renderer.render(cell.data, args.camera)
        finally:
            renderer.close()
        save_png(out, img)
        print(f"wrote {out} ({width}x{height}, camera {args.camera})")
        return 0
    out = check_output_file(args.out, "--out", (".mp4",))
    from twin.config import load_config
    from twin.render.episode import record, render_video

    cfg = load_config(args.config)
    policies = args.compare.split(",") if args.compare else [args.policy]
    if args.compare and (len(policies) != 2 or not all(policies)):
        raise TwinError(f"--compare takes two policies separated by a comma, got {args.compare!r}")
    t0 = time.perf_counter()
    recordings = [record(cfg, p, args.seconds, args.fps, args.speedup, args.seed, args.start) for p in policies]
    stats = render_video(recordings, out, width, height, args.fps, args.camera)
    wall = time.perf_counter() - t0
    print(f"wrote {out}: {stats['frames']} frames ({args.seconds:g} s at {args.fps} fps, {args.speedup:g}x), "
          f"{wall:.1f} s wall ({stats['physics_wall_s']:.1f} s physics, {stats['compose_wall_s']:.1f} s render+encode)")
    return 0


def _add_render(sub) -> None:
    p = sub.add_parser("render", help="stills and episode videos of the cell (offscreen, EGL)")
    p.add_argument("--still", action="store_true", help="one PNG of the cell instead of a video")
    p.add_argument("--bench", action="store_true", help="measure the video pipeline against the raw renderer")
    p.add_argument("--camera", default="overview", help="overview or closeup (default overview)")
    p.add_argument("--size", default=None, help="WxH in pixels, 16 to 4096 a side (default 1280x720 stills, "
                                                "640x480 videos)")
    p.add_argument("--policy", default="static", help="static, feedback, or a policy directory")
    p.add_argument("--compare", default=None, help="two policies side by side, e.g. static,policies/dqn")
    p.add_argument("--backend", default="physics", choices=("physics",),
                   help="physics (videos always show the physics)")
    p.add_argument("--seconds", type=_number(0.0, 3600.0, lo_open=True), default=10.0,
                   help="video length [s], above 0 and at most 3600 (default 10)")
    p.add_argument("--speedup", type=_number(0.0, 3600.0, lo_open=True), default=1.0,
                   help="simulated seconds per video second, above 0 and at most 3600 (default 1)")
    p.add_argument("--start", type=_number(0.0, 86400.0), default=0.0,
                   help="line time [s] where the clip starts; the physics runs there from 0 (default 0)")
    p.add_argument("--fps", type=_integer(1, 120), default=30, help="video frames per second, 1 to 120 (default 30)")
    _seed_arg(p, "the run")
    p.add_argument("--config", default=None, help="TOML config overlaying the defaults")
    p.add_argument("--out", default=None, help="the .png (with --still) or .mp4 file to write")
    p.add_argument("--json", action="store_true", help="--bench: print one JSON object on stdout")
    _ray_arg(p)
    p.set_defaults(func=_cmd_render)


def _load_validation(args: argparse.Namespace):
    from twin.config import load_config
    from twin.robot.backends import CalibratedBackend
    from twin.validate import parse_station_map, robot_time_model
    from twin.validate.logs import read_log

    cfg = load_config(args.config)
    station_map = parse_station_map(args.station_map)
    log = read_log(args.log, break_threshold_s=args.break_threshold, day_start_hour=cfg.line.day_start_hour)
    model, base_scale = robot_time_model(cfg)
    return cfg, station_map, log, model, base_scale, CalibratedBackend(cfg, table=model.table)


def _cmd_validate(args: argparse.Namespace) -> int:
    from twin.io import check_output_dir
    from twin.validate.compare import validate
    from twin.validate.report import print_validation

    plots = check_output_dir(args.plots, "--plots", create=False) if args.plots else None
    cfg, station_map, log, model, _, backend = _load_validation(args)
    result, samples = validate(log, cfg, backend, model, station_map, args.tolerance, seed=args.seed)
    if plots:
        from twin.validate.plots import plot_validation

        plot_validation(samples, plots)
    if args.json:
        print(json.dumps(result))
    else:
        print_validation(result)
    return 0 if result["pass"] else 1


def _cmd_calibrate(args: argparse.Namespace) -> int:
    from twin.config import config_to_toml
    from twin.io import check_output_file, write_text_atomic
    from twin.validate.calibrate import calibrate
    from twin.validate.compare import conditions

    out = check_output_file(args.out, "--out", (".toml",))
    cfg, station_map, log, model, base_scale, _ = _load_validation(args)
    cond = conditions(log, cfg)
    fitted, fits = calibrate(log, cfg, cond, model, station_map, base_scale)
    write_text_atomic(out, "# Fitted by `twin calibrate` to " + str(log.path) + "\n" + config_to_toml(fitted))
    for f in fits:
        print(f.describe())
    for fb in cond.fallbacks:
        print(f"fallback: {fb}")
    print(f"wrote {out}")
    return 0


def _add_validate_and_calibrate(sub) -> None:
    for name, helptext, func in (("validate", "compare the twin with a real line's log", _cmd_validate),
                                 ("calibrate", "fit the twin to a real line's log", _cmd_calibrate)):
        p = sub.add_parser(name, help=helptext)
        p.add_argument("--log", required=True, help="CSV log (cycles or completions; see the README)")
        p.add_argument("--config", default=None, help="TOML config overlaying the defaults")
        p.add_argument("--station-map", default=None, help="robot=NAME,human=NAME (default robot, human)")
        p.add_argument("--break-threshold", type=_number(0.0, 1e6, lo_open=True), default=None,
                       help="completions logs: a gap longer than this [s] is a stoppage (default 5 x median)")
        _seed_arg(p, "the twin's draws")
        if name == "validate":
            p.add_argument("--tolerance", type=_number(0.0, 1.0, lo_open=True), default=0.05,
                           help="allowed |bias| of a station's mean cycle time, a fraction (default 0.05)")
            p.add_argument("--plots", default=None, help="folder for histogram and CDF overlays")
            p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
        else:
            p.add_argument("--out", required=True, help="the fitted config, a .toml file to write")
        p.set_defaults(func=func)


def _cmd_bench(args: argparse.Namespace) -> int:
    from twin.bench import print_bench, run_bench, run_line_bench

    if args.rl:
        from twin.experiments.bench import run_rl_bench

        result = run_rl_bench()
    elif args.parallel:
        from twin.parallel_bench import print_parallel_bench, run_parallel_bench

        result = run_parallel_bench()
        if not args.json:
            print_parallel_bench(result)
            return 0
    elif args.line:
        result = run_line_bench(days=args.days)
    else:
        result = run_bench(cycles=args.cycles, repeats=args.repeats)
    if args.json:
        print(json.dumps(result))
    else:
        print_bench(result, "rl" if args.rl else "line" if args.line else "cell")
    return 0


def _cmd_tune(args: argparse.Namespace) -> int:
    from twin.config import load_config
    from twin.control.tuning import GRIDS, tune_feedback

    cfg = load_config(args.config)
    grid = GRIDS[args.controller]
    result = tune_feedback(cfg, Path(args.out), seeds=args.seeds, weeks=args.weeks, backend_name=args.backend,
                           config_name=args.config or "", force=args.force, grid=grid)
    best = result["best"]
    keys = ", ".join(f"{k} = {best[k]:g}" for k in grid)
    print(f"tuned the {args.controller} controller over {result['points']} points x {args.seeds} training seeds x "
          f"{args.weeks} weeks: {keys}; {best['cost_per_good_product']:.4f} EUR per good product, "
          f"{best['good_products']:.0f} good products per run; wrote {result['out']}/controller.toml")
    return 0


def _add_tune(sub) -> None:
    from twin.robot.backends import BACKENDS

    p = sub.add_parser("tune", help="tune a classical controller on training seeds (feedback)")
    p.add_argument("controller", choices=("feedback", "feedback-breaks"),
                   help="the controller to tune: feedback (reactive, the learners' rival) or feedback-breaks (told the "
                        "break schedule: the reference for anticipation)")
    p.add_argument("--config", default=None, help="TOML config overlaying the defaults (the scenario to tune for)")
    p.add_argument("--seeds", type=_integer(1, 100), default=3, help="training seeds, from 1000 on (default 3)")
    p.add_argument("--weeks", type=_integer(1, 52), default=1, help="weeks per seed (default 1)")
    p.add_argument("--backend", default="calibrated", choices=BACKENDS, help="robot backend (default calibrated)")
    p.add_argument("--out", default="runs/feedback-tuned", help="controller folder (default runs/feedback-tuned)")
    p.add_argument("--force", action="store_true", help="replace a tuned controller in --out")
    _ray_arg(p)
    p.set_defaults(func=_cmd_tune)


def _add_bench(sub) -> None:
    p = sub.add_parser("bench", help="measure speed against raw mj_step")
    p.add_argument("--cycles", type=_integer(1, 1000), default=2, help="cycles per repeat, 1 to 1000 (default 2)")
    p.add_argument("--repeats", type=_integer(1, 1000), default=5,
                   help="repeats, 1 to 1000; medians are reported (default 5)")
    p.add_argument("--days", type=_integer(1, 1000), default=20,
                   help="with --line: one-day runs per controller, 1 to 1000; medians are reported (default 20)")
    kind = p.add_mutually_exclusive_group()
    kind.add_argument("--line", action="store_true", help="time a simulated day of the calibrated line instead")
    kind.add_argument("--rl", action="store_true", help="time the environment and DQN training (vs SB3)")
    kind.add_argument("--parallel", action="store_true",
                      help="time Ray: its start, a physics sweep on 1 and 2 workers, vectorised physics envs")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(func=_cmd_bench)


def _cmd_convert(args: argparse.Namespace) -> int:
    from twin.experiments.convert import convert_folder

    for folder in args.folders:
        done = convert_folder(Path(folder))
        print(f"{folder}: {'converted ' + ', '.join(done) if done else 'nothing to convert'}")
    return 0


def _add_convert(sub) -> None:
    p = sub.add_parser("convert", help="convert policy.pt / checkpoint.pt folders of the earlier torch format")
    p.add_argument("folders", nargs="+", help="policy or run folders holding policy.pt or checkpoint.pt")
    p.set_defaults(func=_cmd_convert)


def _cmd_build_cell(args: argparse.Namespace) -> int:
    from twin.cell.compose import cell_xml_text
    from twin.io import check_output_file, write_text_atomic

    out = check_output_file(args.out, "--out", (".xml",)) if args.out else _cell_xml()
    write_text_atomic(out, cell_xml_text())
    print(f"wrote {out}")
    return 0


def _add_build_cell(sub) -> None:
    p = sub.add_parser("build-cell", help="recompose assets/mjcf/cell.xml")
    p.add_argument("--out", default=None, help="output .xml path (default assets/mjcf/cell.xml)")
    p.set_defaults(func=_cmd_build_cell)


def _parser() -> argparse.ArgumentParser:
    from twin import __version__

    parser = _Parser(prog="twin", description=__doc__.split("\n")[0])
    parser.add_argument("--version", action="version", version=f"twin {__version__}")
    parser.add_argument("--quiet", action="store_true", help="no progress bars on stderr")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for add in (_add_cycle, _add_simulate, _add_train, _add_evaluate, _add_tune, _add_study, _add_render,
                _add_validate_and_calibrate, _add_bench, _add_build_cell, _add_convert):
        add(sub)
    return parser


_GL_COMMANDS = {"render"}
"""Sub-commands that open an OpenGL context; the others import MuJoCo without GL."""


def _import_mujoco(needs_gl: bool) -> bool:
    """Import MuJoCo before anything else does: with the user's MUJOCO_GL backend
    for rendering (a missing one is a one-line error), else with GL disabled, so
    that simulate, validate and cycle work without any GL stack."""
    if "mujoco" in sys.modules:
        return True
    if not needs_gl:
        saved = os.environ.get("MUJOCO_GL")
        os.environ["MUJOCO_GL"] = "disable"
        try:
            import mujoco  # noqa: F401
        finally:
            if saved is None:
                del os.environ["MUJOCO_GL"]
            else:
                os.environ["MUJOCO_GL"] = saved
        return True
    try:
        import mujoco  # noqa: F401
    except Exception as exc:  # the GL bindings raise ImportError, AttributeError, RuntimeError
        from twin.render.renderer import gl_error_message

        print(f"twin: error: {gl_error_message(exc)}", file=sys.stderr)
        return False
    return True


def _refuse_empty_values(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """An option given as an empty string is a mistake, never "use the default"."""
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for action in sub.choices[args.command]._actions:
        if action.option_strings and getattr(args, action.dest, None) == "":
            raise TwinError(f"{action.option_strings[-1]} is empty; give a value or leave the flag out")


def _command_of(argv: list[str]) -> str | None:
    return next((a for a in argv if not a.startswith("-")), None)


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``twin`` console script."""
    from twin import progress
    from twin.io import Terminated, install_sigterm_handler, terminated

    argv = sys.argv[1:] if argv is None else list(argv)
    install_sigterm_handler()
    try:
        if not _import_mujoco(_command_of(argv) in _GL_COMMANDS):
            return 2
        parser = _parser()
        args = parser.parse_args(argv)
        _refuse_empty_values(parser, args)
        progress.set_enabled(not args.quiet)
        _use_cluster(args)
        return args.func(args)
    except TwinError as exc:
        print(f"twin: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("twin: interrupted", file=sys.stderr)
        return 130
    except Terminated:
        print("twin: terminated", file=sys.stderr)
        return 143
    except ImportError:
        if terminated():  # the SIGTERM landed inside an extension's initialisation
            print("twin: terminated", file=sys.stderr)
            return 143
        raise


if __name__ == "__main__":
    sys.exit(main())
