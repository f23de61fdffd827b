"""``twin cycle``, ``twin build-cell``, ``twin cell``, ``twin export`` and ``twin convert``: the
physical cell and its files."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from twin.cli.args import args_config, config_arg, integer, json_arg, progress_message, seed_arg, speed_factor, speed_list
from twin.errors import TwinError

__all__ = ["add"]


def _cmd_cycle(args: argparse.Namespace) -> int:
    from twin.experiments.cycles import cycles_with_operator, run_cycles
    from twin.io import output_file

    plot_path = output_file(args.plot, "--plot", args.force, (".png",)) if args.plot else None
    if plot_path and not args.speeds:
        raise TwinError("--plot draws a sweep; give the speed factors with --speeds, e.g. --speeds 0.5,1,1.5")
    overrides = {"safety": {"mode": args.safety}} if args.safety else None
    cfg = args_config(args, overrides, {"safety.mode": "--safety"})
    mjcf = Path(args.mjcf) if args.mjcf else None
    if args.with_operator:
        if args.speeds or args.plot:
            raise TwinError("--with-operator runs one speed; use --speed, not --speeds or --plot")
        out = cycles_with_operator(cfg, mjcf, args.speed, args.cycles, args.seed, progress=progress_message)
        if args.json:
            print(json.dumps(out))
            return 0
        for k, c in enumerate(out["cycles"], 1):
            sep = "-" if c["min_separation_m"] is None else f"{c['min_separation_m']:.3f} m"
            print(f"cycle {k}: {c['cycle_time_s']:.2f} s, slowed {c['safety_slowdown_s']:.2f} s, "
                  f"{c['protective_stops']} stops, min separation {sep}")
        print(f"{len(out['cycles'])} cycles at SF {args.speed} beside the operator ({cfg.safety.mode}): mean cycle "
              f"time {out['mean_cycle_time_s']:.2f} s, {out['safety_slowdown_s']:.1f} s lost, "
              f"{out['protective_stops']} stops")
        cost = out["safety_cost"]
        if cost["products_per_shift"] is not None:
            print(f"safety costs {cost['seconds_per_cycle']:.2f} s a cycle ({100 * cost['share_of_cycle']:.1f}%), "
                  f"{cost['products_per_shift']:.1f} of the robot's products a {cost['shift_hours']:g} h shift")
        return 0

    def show(k: int, report) -> None:
        if args.json or args.speeds:
            return
        ops = ", ".join(f"{op.name} {op.duration_s:.2f} s {op.energy_j:.0f} J" for op in report.operations)
        outcome = (f"delivered to slot {report.slot}" if report.delivered
                   else f"SCRAPPED [{', '.join(report.defects)}] ({report.fault})")
        print(f"cycle {k + 1}: {report.cycle_time_s:.2f} s, {report.energy_j:.0f} J  [{ops}]  {outcome}")

    speeds = args.speeds or [args.speed]  # each checked against the cell's range by the argument's type
    result = run_cycles(cfg, mjcf, speeds, args.cycles, args.seed, on_cycle=show)
    sweep = result.pop("sweep")
    run = result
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
    print(f"{run['physics_steps']} physics steps, {run['sim_time_s']:.1f} s simulated in {run['wall_s']:.2f} s wall "
          f"({run['realtime_factor']:.0f}x real time)", file=sys.stderr if args.json else sys.stdout)
    return 0


def _cmd_build_cell(args: argparse.Namespace) -> int:
    from twin.cell.compose import cell_xml_text
    from twin.config import config_cell
    from twin.io import output_file, write_text_atomic

    out = output_file(args.out, "--out", args.force, (".xml",))
    cell = config_cell(args_config(args))
    write_text_atomic(out, cell_xml_text(cell))
    print(f"wrote {out} (the cell {cell.name}, composed; plain MuJoCo loads it)")
    return 0


def _cmd_cell_check(args: argparse.Namespace) -> int:
    from twin.cell.spec import load_cell
    from twin.robot.cellcheck import check_cell

    from twin.config import load_config, motion_params
    from twin.robot.slowdown import SlowdownTable
    from twin.robot.table import CycleTable

    cell = load_cell(args.file, flag="twin cell check")
    found = check_cell(cell, physics=args.physics)
    print("".join(f"{cell.name}: {h.line()}\n" for h in found.physics if h.held), end="")
    for problem in found.problems:
        print(f"{cell.name}: {problem}")
    if found.nominal_ct_s is not None:
        print(f"{cell.name}: nominal cycle time at SF 1: {found.nominal_ct_s:.2f} s (timed paths and waits; the "
              "physics adds the settling)")
    if found.ok:
        cfg = load_config(overrides={"cell": str(cell.folder)})
        params = motion_params(cfg, cell)
        print(f"{cell.name}: ok; its calibrated tables (`twin cell tables --cell {args.file}`): the cycle table "
              f"{CycleTable.sweep_eta(cell, params)}, the safety slowdown by kinematic replay "
              f"{SlowdownTable.sweep_eta(cfg, cell, 'replay')}")
        return 0
    print(f"{cell.name}: {len(found.problems)} problem{'s' if len(found.problems) > 1 else ''}", file=sys.stderr)
    return 1


def _cmd_cell_new(args: argparse.Namespace) -> int:
    from twin.cell.spec import CELLS
    from twin.io import write_text_atomic

    name = args.name.strip()
    from twin.cell.spec import NAME_RULE, is_name

    if not is_name(name):  # the one rule a cell file's names follow (twin/cell/spec.py)
        raise TwinError(f"cell name {args.name!r}: use {NAME_RULE}")
    folder = Path(args.dir) / name
    path = folder / "cell.toml"
    if path.exists():
        raise TwinError(f"{path} exists; choose another name or --dir (nothing was overwritten)")
    folder.mkdir(parents=True, exist_ok=True)
    write_text_atomic(path, (CELLS / "starter.toml").read_text(encoding="utf-8").replace("{name}", name))
    print(f"wrote {path}; check it with `twin cell check {folder}` and run it with `twin cycle --cell {folder}`")
    return 0


def _cmd_cell_arm(args: argparse.Namespace) -> int:
    from twin.cell import catalogue
    from twin.cell.arm_mjcf import arm_mjcf
    from twin.io import output_file, write_text_atomic

    out = output_file(args.out, "--out", args.force, (".xml",))  # before the catalogue is read
    robot = catalogue.robot(args.name)
    if not robot.generated:
        raise TwinError(f"robot {robot.name}: its MJCF ({robot.mjcf_path}) is written by hand; only an entry with "
                        "a [links] table is generated")
    write_text_atomic(out, arm_mjcf(robot))
    print(f"wrote {out} (the {robot.name}, from {Path(robot.folder) / 'robot.toml'})")
    return 0


def _cmd_cell_tables(args: argparse.Namespace) -> int:
    import time

    from twin.robot.backends import cycle_table
    from twin.robot.slowdown import SlowdownTable

    cfg = args_config(args)
    t0 = time.perf_counter()
    table = cycle_table(cfg, progress=progress_message, workers=args.workers)
    t1 = time.perf_counter()
    out = {"cell": cfg.cell, "cycle_table": table.key,
           "cycle_table_s": t1 - t0, "workers": args.workers}
    if cfg.safety.mode != "off":
        slow = SlowdownTable.load_or_build(cfg, progress=progress_message, method=args.method, workers=args.workers)
        out.update(slowdown=slow.key, slowdown_s=time.perf_counter() - t1, method=args.method or "physics or replay")
    if args.json:
        print(json.dumps(out))
    else:
        print(f"cycle table {table.key}: {out['cycle_table_s']:.0f} s" + (
            f"; safety slowdown {out['slowdown']} ({out['method']}): {out['slowdown_s']:.0f} s" if "slowdown" in out
            else ""))
    return 0


def _cmd_export_urscript(args: argparse.Namespace) -> int:
    from twin.config import config_cell
    from twin.experiments.urscript import export_urscript
    from twin.io import output_file, write_text_atomic
    from twin.robot.backends import motion_params

    out = output_file(args.out, "--out", args.force, (".script", ".urscript"))
    cfg = args_config(args)
    cell = config_cell(cfg)
    write_text_atomic(out, export_urscript(cell, args.speed, motion_params(cfg, cell)))
    print(f"wrote {out}: the cell {cell.name}'s routine at SF {args.speed:g}, one cycle per buffer slot")
    return 0


def _cmd_convert(args: argparse.Namespace) -> int:
    from twin.experiments.convert import convert_folder

    for folder in args.folders:
        done = convert_folder(Path(folder))
        print(f"{folder}: {'converted ' + ', '.join(done) if done else 'nothing to convert'}")
    return 0


def add(sub) -> None:
    """Add ``cycle``, ``build-cell`` and ``convert`` to the sub-command parsers ``sub``."""
    from twin.motion.params import CELL_SF_MAX, CELL_SF_MIN

    p = sub.add_parser("cycle", help="run N robot cycles in MuJoCo")
    p.add_argument("--speed", type=speed_factor, default=1.0,
                   help=f"speed factor SF, dimensionless ({CELL_SF_MIN:g} to {CELL_SF_MAX:g}; default 1.0)")
    p.add_argument("--speeds", type=speed_list, default=None,
                   help="a sweep instead: comma-separated speed factors, --cycles each, one table row each")
    p.add_argument("--cycles", type=integer(1, 10_000), default=1, help="number of cycles (1 to 10000; default 1)")
    seed_arg(p, "the infeed pose jitter")
    config_arg(p, " (energy model, process window)")
    p.add_argument("--mjcf", default=None, help="the cell's compiled scene, an MJCF file (default: composed from "
                                               "the cell file; `twin build-cell` writes one)")
    p.add_argument("--plot", default=None, help="with --speeds: write CT, energy and defect rate over SF to this PNG")
    p.add_argument("--force", action="store_true", help="replace an existing --plot file")
    p.add_argument("--with-operator", action="store_true",
                   help="run the cycles on the line beside an operator working through eq. 4 cycles, with the "
                        "safety function on (--safety)")
    p.add_argument("--safety", default=None, choices=("ssm", "reduced_zone", "off"),
                   help="safety mode, overriding the config's [safety] mode (default: the config's, ssm)")
    json_arg(p)
    p.set_defaults(func=_cmd_cycle)

    p = sub.add_parser("build-cell", help="write a cell's composed scene as MJCF that plain MuJoCo loads")
    config_arg(p, " (its cell)")
    p.add_argument("--out", required=True, help="the .xml file to write (assets/mjcf/cell.xml is glue-join's, "
                                                "committed)")
    p.add_argument("--force", action="store_true", help="replace an existing --out file")
    p.set_defaults(func=_cmd_build_cell)

    p = sub.add_parser("cell", help="check a cell file, start a new one, or generate a catalogue arm's MJCF")
    cell_sub = p.add_subparsers(dest="cell_command", required=True, metavar="{check,new,tables,arm}")
    q = cell_sub.add_parser("check", help="check a cell file before running it: reach, joint limits, collisions "
                                          "with fixtures, payload, the buffer's slots; one line per problem")
    q.add_argument("file", help="a cell.toml, its folder, or a shipped cell's name")
    q.add_argument("--physics", action="store_true",
                   help="also run one physics cycle at the cell's lowest and highest SF and say whether the cup held "
                        "every part (about a second a cycle)")
    q.set_defaults(func=_cmd_cell_check)
    q = cell_sub.add_parser("new", help="write a commented starter cell file that passes the check")
    q.add_argument("name", help="the cell's name (its folder's)")
    q.add_argument("--dir", default="cells", help="where its folder goes (default cells)")
    q.set_defaults(func=_cmd_cell_new)
    q = cell_sub.add_parser("tables", help="build every calibrated table the line needs for a cell (the cycle "
                                           "table, the safety slowdown) into the user cache, each announced with its ETA")
    config_arg(q, " (its cell, safety and operator)")
    q.add_argument("--workers", type=integer(1, 1024), default=None,
                   help="Ray workers at once (default: every CPU Ray has)")
    q.add_argument("--method", default=None, choices=("physics", "replay"),
                   help="how the safety slowdown is swept (default: the physics' table where one is on disk, "
                        "else kinematic replay)")
    json_arg(q)
    q.set_defaults(func=_cmd_cell_tables)
    q = cell_sub.add_parser("arm", help="generate a catalogue arm's MJCF from its robot.toml (DH table, masses, limits)")
    q.add_argument("name", help="the catalogue arm, e.g. ur10e")
    q.add_argument("--out", required=True, help="the .xml file to write")
    q.add_argument("--force", action="store_true", help="replace an existing --out file")
    q.set_defaults(func=_cmd_cell_arm)

    p = sub.add_parser("export", help="export the cell's routine for a real robot")
    export_sub = p.add_subparsers(dest="export_command", required=True, metavar="{urscript}")
    q = export_sub.add_parser("urscript", help="the routine as a URScript program: movej/movel with the twin's "
                                               "waypoints and timing at one SF, the vacuum's output, the waits")
    config_arg(q, " (its cell and robot settings)")
    q.add_argument("--speed", type=speed_factor, default=1.0, help="speed factor SF (default 1.0)")
    q.add_argument("--out", required=True, help="the .script file to write")
    q.add_argument("--force", action="store_true", help="replace an existing --out file")
    q.set_defaults(func=_cmd_export_urscript)

    p = sub.add_parser("convert", help="convert policy.pt / checkpoint.pt folders of the earlier torch format")
    p.add_argument("folders", nargs="+", help="policy or run folders holding policy.pt or checkpoint.pt")
    p.set_defaults(func=_cmd_convert)
