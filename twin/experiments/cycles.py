"""``twin cycle``: robot cycles in MuJoCo, alone or beside the operator, and their sweep over SF.

:func:`run_cycles` runs N cycles at each speed factor from a seeded start, the buffer
emptied between cycles (no human in the loop), and aggregates each speed's cycle time,
energy and defects; :func:`cycles_with_operator` runs them on the line beside an
operator working through eq. 4 cycles, with the config's safety function on. Both
return the JSON objects that ``twin cycle --json`` prints.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from twin.config import TwinConfig
from twin.errors import TwinError

__all__ = ["run_cycles", "cycles_with_operator"]


def run_cycles(cfg: TwinConfig, mjcf: Path | None, speeds: Sequence[float], cycles: int, seed: int,
               on_cycle: Callable | None = None) -> dict:
    """``cycles`` robot cycles of the config's cell (its model from ``mjcf`` when given) at each of
    ``speeds`` in the physics, each speed from a generator of ``seed``. ``on_cycle(k, report)`` is
    called after each (the CLI prints it).

    Returns ``{"sweep": [per speed: speed_factor, cycles (reports as JSON), mean_cycle_time_s,
    mean_energy_j, defect_rate, defects {class: n}], "sim_time_s", "physics_steps", "wall_s",
    "realtime_factor"}``."""
    from twin.config import config_cell
    from twin.robot.backends import motion_params
    from twin.robot.physics import PhysicsCell
    from twin.robot.quality import DEFECT_CLASSES

    spec = config_cell(cfg)
    cell = PhysicsCell(mjcf, motion_params(cfg, spec), energy=cfg.energy, process=cfg.process, cell=spec)
    slots = spec.buffer.slots
    t0 = time.perf_counter()
    sweep = []
    for sf in speeds:
        rng = np.random.default_rng(seed)
        reports = []
        for k in range(cycles):
            report = cell.run_cycle(sf, rng, k % slots)
            reports.append(report)
            cell.clear_buffer()  # no human in the loop: the buffer is emptied between cycles
            if on_cycle is not None:
                on_cycle(k, report)
        sweep.append({
            "speed_factor": sf,
            "cycles": [r.to_json(cell.energy) for r in reports],
            "mean_cycle_time_s": float(np.mean([r.cycle_time_s for r in reports])),
            "mean_energy_j": float(np.mean([r.energy_j for r in reports])),
            "defect_rate": sum(r.scrapped for r in reports) / len(reports),
            "defects": {c: sum(c in r.defects for r in reports) for c in DEFECT_CLASSES},
        })
    wall = time.perf_counter() - t0
    sim = cell.time_s
    return {"sweep": sweep, "sim_time_s": sim, "physics_steps": cell.physics_steps, "wall_s": wall,
            "realtime_factor": sim / wall if wall > 0 else float("inf")}


def cycles_with_operator(cfg: TwinConfig, mjcf: Path | None, speed: float, cycles: int, seed: int,
                         progress: Callable[[str], None] | None = None) -> dict:
    """The robot's cycles on the line beside an operator who works through eq. 4 cycles (the first
    shift's), so that places and takes overlap as on the line; each cycle reports the safety
    function's slowdown, stops and separation.

    Returns ``{"speed_factor", "safety_mode", "cycles", "mean_cycle_time_s", "safety_slowdown_s",
    "protective_stops", "min_separation_m", "safety_cost", "sim_time_s", "wall_s"}``
    (``safety_cost``: :func:`safety_cost`)."""
    from twin.line import Line
    from twin.robot.backends import PhysicsBackend, cycle_table

    if cfg.safety.mode == "off":
        raise TwinError("--with-operator shows the safety function; choose one with --safety ssm or "
                        "--safety reduced_zone (the config's [safety] mode is off)")
    backend = PhysicsBackend(cfg, mjcf, table=cycle_table(cfg, mjcf, progress=progress))
    line = Line(cfg, backend, np.random.default_rng(seed), days=1, trace=False)
    t0 = time.perf_counter()
    reports = []
    while len(reports) < cycles and not line.done:
        line.step(speed)
        if backend.last_report is not None and not line.done:
            reports.append(backend.last_report)
    wall = time.perf_counter() - t0
    rows = [r.to_json(backend.cell.energy) for r in reports]
    seps = [c["min_separation_m"] for c in rows if c["min_separation_m"] is not None]
    mean_ct = float(np.mean([r.cycle_time_s for r in reports]))
    lost = float(sum(c["safety_slowdown_s"] for c in rows))
    return {
        "speed_factor": speed, "safety_mode": cfg.safety.mode, "cycles": rows,
        "mean_cycle_time_s": mean_ct,
        "safety_slowdown_s": lost,
        "protective_stops": int(sum(c["protective_stops"] for c in rows)),
        "min_separation_m": min(seps) if seps else None,
        "safety_cost": safety_cost(mean_ct, lost / len(reports), cfg.line.shift_hours),
        "sim_time_s": backend.cell.time_s, "wall_s": wall,
    }


def safety_cost(mean_cycle_time_s: float, lost_s_per_cycle: float, shift_hours: float) -> dict:
    """What the safety function costs the robot [s a cycle, products a shift]: the seconds it adds
    to a cycle beside the operator (slowed and stopped), and the robot's products a shift of
    ``shift_hours`` [h] that it costs, the robot running back to back (its capacity, at
    ``shift_hours * 3600 / CT`` a shift, with and without those seconds)."""
    shift_s = shift_hours * 3600.0
    alone = mean_cycle_time_s - lost_s_per_cycle
    return {"seconds_per_cycle": lost_s_per_cycle,
            "share_of_cycle": lost_s_per_cycle / mean_cycle_time_s if mean_cycle_time_s > 0 else None,
            "products_per_shift": shift_s / alone - shift_s / mean_cycle_time_s if alone > 0 else None,
            "shift_hours": shift_hours}
