"""``twin bench --line``: how fast the calibrated line simulates a day, with raw ``mj_step`` as yardstick."""

from __future__ import annotations

import statistics
import time

import mujoco
import numpy as np

from twin.robot.physics import PhysicsCell

__all__ = ["run_line_bench"]


def run_line_bench(days: int = 20, seed: int = 0) -> dict:
    """Wall time of one simulated day (3 x 8 h) on the calibrated backend [s],
    median over ``days`` one-day runs, for the static and feedback controllers;
    with the raw ``mj_step`` rate of cell.xml at rest measured in the same run as
    the machine's yardstick."""
    from twin.config import load_config
    from twin.control import FeedbackController, StaticController
    from twin.line import Line
    from twin.robot.backends import CalibratedBackend, cycle_table

    cfg = load_config()
    table = cycle_table(cfg)
    backend = CalibratedBackend(cfg, table=table)
    out: dict = {"days": days}
    for controller in (StaticController(), FeedbackController(cfg, table)):
        walls, decisions = [], 0
        for d in range(days):
            line = Line(cfg, backend, np.random.default_rng(seed + d), trace=False)
            controller.reset()
            t0 = time.perf_counter()
            line.run(controller)
            walls.append(time.perf_counter() - t0)
            decisions += line.counters.made
        out[controller.name] = {"day_wall_s": statistics.median(walls),
                                "decisions_per_day": decisions / days}
    cell = PhysicsCell()
    t0 = time.perf_counter()
    mujoco.mj_step(cell.model, cell.data, nstep=5000)
    out["raw_idle_step_us"] = (time.perf_counter() - t0) / 5000 * 1e6
    return out
