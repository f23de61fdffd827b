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
import os
import sys
import time
from pathlib import Path

from twin.errors import TwinError

__all__ = ["main"]


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    tmp.write_text(text)
    os.replace(tmp, path)


def _cmd_cycle(args: argparse.Namespace) -> int:
    import numpy as np

    from twin.cell.names import BUFFER_SLOTS
    from twin.robot.physics import PhysicsCell, check_speed_factor
    from twin.motion.routine import MotionParams

    params = MotionParams()
    sf = check_speed_factor(args.speed, params)
    if args.cycles < 1:
        raise TwinError(f"--cycles must be at least 1, got {args.cycles}")
    cell = PhysicsCell(args.mjcf, params)
    rng = np.random.default_rng(args.seed)
    t0 = time.perf_counter()
    reports = []
    for k in range(args.cycles):
        report = cell.run_cycle(sf, rng, k % BUFFER_SLOTS)
        reports.append(report)
        # No human in the loop: the buffer is emptied between cycles.
        cell.clear_buffer()
        if not args.json:
            ops = ", ".join(f"{op.name} {op.duration_s:.2f}" for op in report.operations)
            outcome = f"delivered to slot {report.slot}" if report.delivered else f"SCRAPPED ({report.fault})"
            print(f"cycle {k + 1}: {report.cycle_time_s:.2f} s  [{ops}]  {outcome}")
    wall = time.perf_counter() - t0
    sim = cell.time_s
    out = {
        "speed_factor": sf,
        "cycles": [r.to_json() for r in reports],
        "mean_cycle_time_s": float(np.mean([r.cycle_time_s for r in reports])),
        "sim_time_s": sim,
        "physics_steps": cell.physics_steps,
        "wall_s": wall,
        "realtime_factor": sim / wall if wall > 0 else float("inf"),
    }
    if args.json:
        print(json.dumps(out))
    else:
        delivered = sum(r.delivered for r in reports)
        print(
            f"{args.cycles} cycles at SF {sf}: mean cycle time {out['mean_cycle_time_s']:.2f} s, "
            f"{delivered} delivered, {args.cycles - delivered} scrapped; "
            f"{out['physics_steps']} physics steps, {sim:.1f} s simulated in {wall:.2f} s wall "
            f"({out['realtime_factor']:.0f}x real time)"
        )
    return 0


def _simulate_overrides(args: argparse.Namespace) -> dict:
    line = {}
    if args.start_weekday is not None:
        line["start_weekday"] = args.start_weekday
    if args.shift_order is not None:
        line["shift_order"] = args.shift_order
    if args.target_per_hour is not None:
        line["target_per_hour"] = args.target_per_hour
    return {"line": line} if line else {}


def _cmd_simulate(args: argparse.Namespace) -> int:
    import numpy as np

    from twin.config import load_config
    from twin.line import Line, line_report, write_trace
    from twin.robot.backends import make_backend

    if args.days < 1:
        raise TwinError(f"--days must be at least 1, got {args.days}")
    cfg = load_config(args.config, _simulate_overrides(args))
    progress = (lambda msg: print(f"twin: {msg}", file=sys.stderr))
    backend = make_backend(args.backend, cfg, Path(args.mjcf), progress=progress)
    from twin.control.factory import make_controller

    controller = make_controller(args.policy, cfg, backend)
    line = Line(cfg, backend, np.random.default_rng(args.seed), days=args.days, trace=bool(args.trace))
    t0 = time.perf_counter()
    line.run(controller)
    wall = time.perf_counter() - t0
    report = line_report(line)
    out = {"policy": args.policy, "backend": args.backend, **report, "wall_s": wall}
    if args.trace:
        write_trace(args.trace, line.trace)
    if args.json:
        print(json.dumps(out))
        return 0
    print(f"policy {args.policy}, backend {args.backend}, {args.days} day(s), seed {args.seed}")
    print(f"{'day':>4} {'weekday':>7} {'order':>5} {'shift':>6} {'op':>2} {'products':>8} {'scrap':>5} "
          f"{'robot idle s':>12} {'human idle s':>12} {'robot CT':>8} {'human CT':>8}")
    for d, day in enumerate(out["days"], 1):
        for s in day["shifts"]:
            rct = f"{s['mean_robot_ct_s']:.2f}" if s["mean_robot_ct_s"] is not None else "-"
            hct = f"{s['mean_human_ct_s']:.2f}" if s["mean_human_ct_s"] is not None else "-"
            print(f"{d:>4} {day['weekday']:>7} {day['shift_order']:>5} {s['shift']:>6} {s['operator']:>2} "
                  f"{s['products']:>8} {s['scrapped']:>5} {s['robot_idle_s']:>12.1f} {s['human_idle_s']:>12.1f} "
                  f"{rct:>8} {hct:>8}")
    if args.days > 1:
        from twin.line.report import breakdown

        groups = breakdown(out)
        for key, title in (("by_weekday", "weekday"), ("by_shift_order", "shift order")):
            print(f"per {title}:")
            for name, g in groups[key].items():
                print(f"  {name:>6}: {g['days']} day(s), {g['products']} products, "
                      f"robot idle {g['robot_idle_s']:.0f} s, human idle {g['human_idle_s']:.0f} s")
    t = out["totals"]
    print(f"totals: {t['products']} products, {t['scrapped']} scrapped, robot idle {t['robot_idle_s']:.1f} s, "
          f"human idle {t['human_idle_s']:.1f} s, idle {t['idle_s']:.1f} s; {wall:.3f} s wall")
    return 0


def _cmd_train(args: argparse.Namespace) -> int:
    from twin.config import load_config
    from twin.rl.train import train

    overrides = {"dqn": {"episodes": args.episodes}} if args.episodes is not None else None
    cfg = load_config(args.config, overrides)
    out = Path(args.out)
    if not args.resume and (out / "checkpoint.pt").exists():
        raise TwinError(f"{out} already holds a training run; pass --resume to continue it or choose another --out")
    result = train(cfg, out, backend_name=args.backend, seed=args.seed, resume=args.resume)
    last = result.rows[-1]
    print(f"trained {len(result.rows)} episodes into {out} ({result.steps} steps this run, "
          f"{result.wall_s:.1f} s wall, {result.steps / max(result.wall_s, 1e-9):.0f} steps/s); last episode: "
          f"score {last['score']:.1f}, {last['products']} products, "
          f"idle {last['robot_idle_s'] + last['human_idle_s']:.0f} s")
    return 0


def _cmd_evaluate(args: argparse.Namespace) -> int:
    from twin.config import load_config
    from twin.robot.backends import make_backend
    from twin.rl.evaluate import evaluate, plot_evaluation

    if args.weeks < 1:
        raise TwinError(f"--weeks must be at least 1, got {args.weeks}")
    overrides = {"line": {"target_per_hour": args.target_per_hour}} if args.target_per_hour else None
    cfg = load_config(args.config, overrides)
    backend = make_backend(args.backend, cfg, progress=lambda m: print(f"twin: {m}", file=sys.stderr))
    names = [args.policy] + [b for b in ("static", "feedback") if b != args.policy]
    result = evaluate(cfg, backend, names, weeks=args.weeks, seed=args.seed)
    if args.plots:
        plot_evaluation(result, Path(args.plots))
    if args.json:
        print(json.dumps(result))
        return 0
    static = result["policies"]["static"]["totals"]
    print(f"{args.weeks} weeks at {cfg.line.target_per_hour:.0f}/h, backend {args.backend}, seed {args.seed}")
    print(f"{'policy':<28} {'products':>8} {'robot idle h':>12} {'human idle h':>12} {'idle vs static':>14} "
          f"{'score':>10} {'80/h products':>13} {'80/h idle h':>11}")
    for name, r in result["policies"].items():
        t, h = r["totals"], r["demand_80"]["totals"]
        change = (t["idle_s"] / static["idle_s"] - 1) * 100 if static["idle_s"] else 0.0
        print(f"{name:<28} {t['products']:>8} {t['robot_idle_s'] / 3600:>12.2f} {t['human_idle_s'] / 3600:>12.2f} "
              f"{change:>+13.1f}% {r['score']:>10.0f} {h['products']:>13} {h['idle_s'] / 3600:>11.2f}")
    for key in ("by_weekday", "by_shift_order"):
        print(f"idle [h] and products {key.replace('_', ' ')}:")
        for name, r in result["policies"].items():
            cells = "  ".join(f"{g}: {(v['robot_idle_s'] + v['human_idle_s']) / 3600:.2f} h / {v['products']}"
                              for g, v in r[key].items())
            print(f"  {name:<26} {cells}")
    return 0


def _cmd_study(args: argparse.Namespace) -> int:
    from twin.config import load_config
    from twin.rl import studies

    cfg = load_config(args.config)
    out = Path(args.out)
    if args.study == "gamma-reward":
        episodes = args.episodes or cfg.dqn.episodes
        path = studies.gamma_reward(cfg, out, episodes=episodes, seed=args.seed)
    else:
        from twin.robot.backends import make_backend

        backend = make_backend("calibrated", cfg)
        sizes = tuple(args.sizes) if args.sizes else studies.GRID_SIZES
        path = studies.grid(cfg, backend, out, steps=args.steps, seed=args.seed, sizes=sizes)
    print(f"wrote {path} and its figure in {out}")
    return 0


def _parse_size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise TwinError(f"--size must look like 640x480, got {text!r}") from None
    if not (16 <= w <= 4096 and 16 <= h <= 4096):
        raise TwinError(f"--size {text} is out of range; use 16..4096 per side")
    return w, h


def _cmd_render(args: argparse.Namespace) -> int:
    import numpy as np

    from twin.render.renderer import STILL, OffscreenRenderer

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
    out = Path(args.out)
    if args.still:
        import cv2

        from twin.robot.physics import PhysicsCell

        cell = PhysicsCell()
        rng = np.random.default_rng(args.seed)
        for slot in range(4):
            cell.run_cycle(1.0, rng, slot)
        cell.begin_cycle(1.0, rng)
        renderer = OffscreenRenderer(cell.model, width, height, STILL)
        if args.camera not in ("overview", "closeup"):
            raise TwinError(f"unknown camera {args.camera!r}; use overview or closeup")
        img = renderer.render(cell.data, args.camera)
        renderer.close()
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = out.with_name(f".{out.stem}.tmp{out.suffix or '.png'}")
        if not cv2.imwrite(str(tmp), img[:, :, ::-1]):
            raise TwinError(f"could not write {out}; use a .png or .jpg name in a writable folder")
        os.replace(tmp, out)
        print(f"wrote {out} ({width}x{height}, camera {args.camera})")
        return 0
    from twin.config import load_config
    from twin.render.episode import record, render_video

    if args.fps < 1 or args.seconds <= 0 or args.speedup <= 0:
        raise TwinError("--fps, --seconds and --speedup must be positive")
    if args.backend != "physics":
        raise TwinError("episode videos show the physics; use --backend physics")
    cfg = load_config(args.config)
    policies = args.compare.split(",") if args.compare else [args.policy]
    if args.compare and len(policies) != 2:
        raise TwinError(f"--compare takes two policies separated by a comma, got {args.compare!r}")
    t0 = time.perf_counter()
    recordings = [record(cfg, p, args.seconds, args.fps, args.speedup, args.seed, args.start) for p in policies]
    stats = render_video(recordings, out, width, height, args.fps, args.camera)
    wall = time.perf_counter() - t0
    print(f"wrote {out}: {stats['frames']} frames ({args.seconds:g} s at {args.fps} fps, {args.speedup:g}x), "
          f"{wall:.1f} s wall ({stats['physics_wall_s']:.1f} s physics, {stats['compose_wall_s']:.1f} s render+encode)")
    return 0


def _load_validation(args: argparse.Namespace):
    from twin.config import load_config
    from twin.robot.backends import CalibratedBackend
    from twin.validate import parse_station_map, robot_time_model
    from twin.validate.logs import read_log

    cfg = load_config(args.config)
    station_map = parse_station_map(args.station_map)
    log = read_log(args.log, break_threshold_s=args.break_threshold, day_start_hour=cfg.line.day_start_hour,
                   shift_hours=cfg.line.shift_hours)
    model, base_scale = robot_time_model(cfg)
    return cfg, station_map, log, model, base_scale, CalibratedBackend(cfg, table=model.table)


def _print_validation(result: dict) -> None:
    print(f"{result['format']} log, {result['rows']} rows; tolerance {result['tolerance_pct']:.1f}%")
    for name, s in result["stations"].items():
        print(f"  {name:>10}: n {s['n']:>6}  real mean {s['real_mean_s']:7.2f} s (median {s['real_median_s']:.2f}, "
              f"p5 {s['real_p5_s']:.2f}, p95 {s['real_p95_s']:.2f})  twin mean {s['twin_mean_s']:7.2f} s "
              f"(median {s['twin_median_s']:.2f}, p5 {s['twin_p5_s']:.2f}, p95 {s['twin_p95_s']:.2f})  "
              f"bias {s['bias_pct']:+.2f}%  MAPE {s['mape_pct']:.2f}%  KS {s['ks']:.3f}  "
              f"{'PASS' if s['pass'] else 'FAIL'}")
    t = result["takt"]
    print(f"  takt {t['takt_s']:.1f} s ({t['demand_per_h']:.0f}/h): real {t['real_throughput_per_h']:.1f}/h, "
          f"twin {t['twin_throughput_per_h']:.1f}/h over {t['available_h']:.1f} h")
    for f in result["fallbacks"]:
        print(f"  fallback: {f}")
    d = result["dropped"]
    if any(d["stoppages"].values()) or d["rows_of_unmapped_stations"]:
        print(f"  dropped: stoppages {d['stoppages']}, {d['rows_of_unmapped_stations']} rows of unmapped "
              f"stations {d['unmapped_stations']}")
    print("PASS" if result["pass"] else "FAIL")


def _cmd_validate(args: argparse.Namespace) -> int:
    from twin.validate.compare import validate

    if not 0 < args.tolerance < 1:
        raise TwinError(f"--tolerance is a fraction such as 0.05, got {args.tolerance}")
    cfg, station_map, log, model, _, backend = _load_validation(args)
    result, samples = validate(log, cfg, backend, model, station_map, args.tolerance, seed=args.seed)
    if args.plots:
        from twin.validate.plots import plot_validation

        plot_validation(samples, Path(args.plots))
    if args.json:
        print(json.dumps(result))
    else:
        _print_validation(result)
    return 0 if result["pass"] else 1


def _cmd_calibrate(args: argparse.Namespace) -> int:
    from twin.config import config_to_toml
    from twin.validate.calibrate import calibrate
    from twin.validate.compare import conditions

    cfg, station_map, log, model, base_scale, _ = _load_validation(args)
    cond = conditions(log, cfg)
    fitted, fits = calibrate(log, cfg, cond, model, station_map, base_scale)
    out = Path(args.out)
    _write_atomic(out, "# Fitted by `twin calibrate` to " + str(log.path) + "\n" + config_to_toml(fitted))
    for f in fits:
        print(f"{f.name:<40} {f.value:10.4f} +- {f.stderr:.4f}  (n = {f.n})")
    for fb in cond.fallbacks:
        print(f"fallback: {fb}")
    print(f"wrote {out}")
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    from twin.bench import run_bench, run_line_bench

    if args.rl:
        from twin.rl.bench import run_rl_bench

        result = run_rl_bench()
        if args.json:
            print(json.dumps(result))
            return 0
        for key, value in result.items():
            print(f"{key}: {value:.1f}" if isinstance(value, float) else f"{key}: {value}")
        if result["sb3_cartpole_steps_per_s"] is None:
            print("(install the bench extra, pip install -e '.[bench]', to time Stable-Baselines3 beside it)")
        return 0
    if args.line:
        result = run_line_bench()
        if args.json:
            print(json.dumps(result))
            return 0
        for name in ("static", "feedback"):
            r = result[name]
            print(f"calibrated line, {name:8s}: {r['day_wall_s'] * 1000:.1f} ms wall per simulated day "
                  f"({r['decisions_per_day']:.0f} robot cycles a day; median of {result['days']} days)")
        print(f"raw mj_step of cell.xml at rest, same run: {result['raw_idle_step_us']:.2f} us")
        return 0
    result = run_bench(cycles=args.cycles, repeats=args.repeats)
    if args.json:
        print(json.dumps(result))
    else:
        print(f"raw mj_step of cell.xml (same steps, replayed): {result['raw_step_us']:.2f} us/step (median)")
        print(f"twin while the arm moves:                       {result['twin_step_us']:.2f} us/step "
              f"({result['overhead_pct']:+.1f}% over raw)")
        print(f"twin wall time per simulated second of motion:  {result['wall_s_per_moving_sim_s'] * 1000:.2f} ms")
        print(f"full cycle at SF 1: {result['cycle_wall_s']:.3f} s wall, "
              f"{result['realtime_factor']:.0f}x real time")
    return 0


def _cmd_build_cell(args: argparse.Namespace) -> int:
    from twin.cell.compose import CELL_XML, cell_xml_text

    out = Path(args.out) if args.out else CELL_XML
    _write_atomic(out, cell_xml_text())
    print(f"wrote {out}")
    return 0


def _parser() -> argparse.ArgumentParser:
    from twin.cell.compose import CELL_XML

    parser = argparse.ArgumentParser(prog="twin", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("cycle", help="run N robot cycles in MuJoCo")
    p.add_argument("--speed", default=1.0, help="speed factor SF (0.5 to 3.0; default 1.0)")
    p.add_argument("--cycles", type=int, default=1, help="number of cycles (default 1)")
    p.add_argument("--seed", type=int, default=0, help="seed of the infeed pose jitter (default 0)")
    p.add_argument("--mjcf", default=str(CELL_XML), help="cell scene (default assets/mjcf/cell.xml)")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(func=_cmd_cycle)

    p = sub.add_parser("simulate", help="run the line: robot -> buffer -> human")
    p.add_argument("--policy", default="static", help="static, feedback, or the path of a trained policy")
    p.add_argument("--backend", default="calibrated", choices=("physics", "calibrated"),
                   help="robot backend (default calibrated)")
    p.add_argument("--days", type=int, default=1, help="working days; day 6 is the next Monday (default 1)")
    p.add_argument("--start-weekday", default=None, help="mon..fri (default from the config: mon)")
    p.add_argument("--shift-order", default=None, help="operators of the AM, midday, PM shifts, e.g. 123")
    p.add_argument("--target-per-hour", type=float, default=None, help="demand [products/h] (default 72)")
    p.add_argument("--config", default=None, help="TOML config overlaying the defaults")
    p.add_argument("--seed", type=int, default=0, help="seed of the run (default 0)")
    p.add_argument("--trace", default=None, help="write one CSV row per completed station cycle")
    p.add_argument("--mjcf", default=str(CELL_XML), help="cell scene (default assets/mjcf/cell.xml)")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(func=_cmd_simulate)

    p = sub.add_parser("train", help="train the DQN that adapts the speed factor")
    p.add_argument("--config", default=None, help="TOML config overlaying the defaults")
    p.add_argument("--episodes", type=int, default=None, help="training episodes (default: config, 500)")
    p.add_argument("--backend", default="calibrated", choices=("physics", "calibrated"))
    p.add_argument("--out", default="runs/dqn", help="run directory (default runs/dqn)")
    p.add_argument("--resume", action="store_true", help="continue from the run directory's last checkpoint")
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=_cmd_train)

    p = sub.add_parser("evaluate", help="a policy against static and feedback (paper Fig. 7, 9, 10)")
    p.add_argument("--policy", required=True, help="static, feedback, or a policy directory")
    p.add_argument("--weeks", type=int, default=3)
    p.add_argument("--target-per-hour", type=float, default=None, help="demand (default 72)")
    p.add_argument("--backend", default="calibrated", choices=("physics", "calibrated"))
    p.add_argument("--config", default=None)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--plots", default=None, help="directory for the figures")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_cmd_evaluate)

    p = sub.add_parser("study", help="the paper's studies: gamma-reward (Fig. 8), grid (Fig. 5)")
    p.add_argument("study", choices=("gamma-reward", "grid"))
    p.add_argument("--config", default=None)
    p.add_argument("--out", default=None, help="output folder (default runs/study-<name>)")
    p.add_argument("--episodes", type=int, default=None, help="gamma-reward: training episodes per run")
    p.add_argument("--steps", type=int, default=5000, help="grid: gradient steps per network")
    p.add_argument("--sizes", type=int, nargs="*", default=None, help="grid: dataset sizes (default 10000 25000)")
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=_cmd_study)

    p = sub.add_parser("render", help="stills and episode videos of the cell (offscreen, EGL)")
    p.add_argument("--still", action="store_true", help="one PNG of the cell instead of a video")
    p.add_argument("--bench", action="store_true", help="measure the video pipeline against the raw renderer")
    p.add_argument("--camera", default="overview", help="overview or closeup")
    p.add_argument("--size", default=None, help="WxH (default 1280x720 stills, 640x480 videos)")
    p.add_argument("--policy", default="static", help="static, feedback, or a policy directory")
    p.add_argument("--compare", default=None, help="two policies side by side, e.g. static,policies/dqn")
    p.add_argument("--backend", default="physics", help="physics (videos always show the physics)")
    p.add_argument("--seconds", type=float, default=10.0, help="video length [s] (default 10)")
    p.add_argument("--speedup", type=float, default=1.0, help="sim seconds per video second (default 1)")
    p.add_argument("--start", type=float, default=0.0, help="sim time [s] where the clip starts (default 0)")
    p.add_argument("--fps", type=int, default=30)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--config", default=None)
    p.add_argument("--out", default=None)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_cmd_render)

    for name, helptext, func in (("validate", "compare the twin with a real line's log", _cmd_validate),
                                 ("calibrate", "fit the twin to a real line's log", _cmd_calibrate)):
        p = sub.add_parser(name, help=helptext)
        p.add_argument("--log", required=True, help="CSV log (cycles or completions; see the README)")
        p.add_argument("--config", default=None)
        p.add_argument("--station-map", default=None, help="robot=NAME,human=NAME (default robot, human)")
        p.add_argument("--break-threshold", type=float, default=None,
                       help="completions logs: a gap longer than this [s] is a stoppage (default 5 x median)")
        p.add_argument("--seed", type=int, default=0)
        if name == "validate":
            p.add_argument("--tolerance", type=float, default=0.05, help="allowed |bias| as a fraction")
            p.add_argument("--plots", default=None, help="directory for histogram and CDF overlays")
            p.add_argument("--json", action="store_true")
        else:
            p.add_argument("--out", required=True, help="the fitted config (TOML) to write")
        p.set_defaults(func=func)

    p = sub.add_parser("bench", help="measure speed against raw mj_step")
    p.add_argument("--cycles", type=int, default=2, help="cycles per repeat (default 2)")
    p.add_argument("--repeats", type=int, default=5, help="repeats; medians are reported (default 5)")
    p.add_argument("--line", action="store_true", help="time a simulated day of the calibrated line instead")
    p.add_argument("--rl", action="store_true", help="time the environment and DQN training (vs SB3)")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(func=_cmd_bench)

    p = sub.add_parser("build-cell", help="recompose assets/mjcf/cell.xml")
    p.add_argument("--out", default=None, help="output path (default assets/mjcf/cell.xml)")
    p.set_defaults(func=_cmd_build_cell)
    return parser


def _mujoco_importable() -> bool:
    """MuJoCo loads its GL backend (MUJOCO_GL) at import; a missing one is a user fix."""
    try:
        import mujoco  # noqa: F401
    except Exception as exc:  # the GL bindings raise ImportError, AttributeError, RuntimeError
        detail = " ".join(str(exc).split())[:120]
        print(f"twin: error: MuJoCo could not load the OpenGL backend MUJOCO_GL="
              f"{os.environ.get('MUJOCO_GL', '')!r} ({type(exc).__name__}: {detail}); install it (EGL: "
              "apt-get install libegl1 libgl1-mesa-dri; OSMesa: apt-get install libosmesa6) or set "
              "MUJOCO_GL=egl", file=sys.stderr)
        return False
    return True


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``twin`` console script."""
    if not _mujoco_importable():
        return 2
    parser = _parser()
    args = parser.parse_args(argv)
    if getattr(args, "func", None) is _cmd_study and args.out is None:
        args.out = f"runs/study-{args.study}"
    try:
        return args.func(args)
    except TwinError as exc:
        print(f"twin: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("twin: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
