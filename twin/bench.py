"""``twin bench``: how fast the physics twin runs on this machine.

Three figures, each against raw ``mj_step`` measured in the same run:

* ``raw_step_us``: median wall time of one raw ``mj_step`` of cell.xml [us],
  replaying the very steps (same states, same controls) that the twin took
  while the arm moved;
* ``twin_step_us``: the twin's wall time per physics step while the arm moves
  [us], everything included (IK for the jittered pick, trajectory sampling,
  settling and part checks); ``overhead_pct`` is its excess over raw;
* ``realtime_factor``: simulated cycle time / wall time of a full cycle; the
  cure is a clock jump, not stepped.

The machine is shared and noisy, so every figure is the median of ``repeats``
runs, and ratios matter more than absolute times.
"""

from __future__ import annotations

import statistics
import time

import mujoco
import numpy as np

from twin.robot.physics import PhysicsCell

__all__ = ["run_bench", "run_line_bench", "print_bench"]


def _replay(cell: PhysicsCell, trace: list) -> tuple[float, int]:
    """Wall time [s] and step count of replaying ``trace`` through raw mj_step."""
    m, d = cell.model, cell.data
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    ctrl = d.ctrl
    wall, steps = 0.0, 0
    for state, rows, suction, substeps in trace:
        mujoco.mj_setState(m, d, state, spec)
        ctrl[cell._suction] = suction
        t0 = time.perf_counter()
        for row in rows:
            ctrl[:6] = row
            mujoco.mj_step(m, d, nstep=substeps)
        wall += time.perf_counter() - t0
        steps += len(rows) * substeps
    return wall, steps


def _run_cycles(cell: PhysicsCell, speed_factor: float, cycles: int, seed: int) -> tuple[float, float, int]:
    """(simulated s, wall s, physics steps) of ``cycles`` cycles from a fresh reset."""
    cell.reset()
    rng = np.random.default_rng(seed)
    sim, wall = 0.0, 0.0
    for k in range(cycles):
        t0 = time.perf_counter()
        report = cell.run_cycle(speed_factor, rng, k % 10)
        wall += time.perf_counter() - t0
        sim += report.cycle_time_s
        cell.clear_buffer()
    return sim, wall, cell.physics_steps


def run_bench(speed_factor: float = 1.0, cycles: int = 2, repeats: int = 5, seed: int = 0) -> dict:
    """Run the benchmark; returns the figures as a dict (see the module docstring).

    Each repeat runs ``cycles`` cycles from a reset, timed; then runs them again
    from the same reset and seed with the step trace on (the twin is
    deterministic, so these are the very same steps) and replays that trace
    through raw ``mj_step``.
    """
    cell = PhysicsCell()
    twin_us, raw_us, rtf, moving_wall_per_sim, cycle_wall = [], [], [], [], []
    for r in range(repeats):
        sim, wall, steps = _run_cycles(cell, speed_factor, cycles, seed + r)
        cell.trace = []
        _, _, traced_steps = _run_cycles(cell, speed_factor, cycles, seed + r)
        trace, cell.trace = cell.trace, None
        raw_wall, raw_steps = _replay(cell, trace)
        assert raw_steps == traced_steps == steps, "the twin must be deterministic"
        twin_us.append(wall / steps * 1e6)
        raw_us.append(raw_wall / raw_steps * 1e6)
        rtf.append(sim / wall)
        cycle_wall.append(wall / cycles)
        moving_wall_per_sim.append(wall / (sim - cycles * cell.params.cure_s))
    twin_med, raw_med = statistics.median(twin_us), statistics.median(raw_us)
    return {
        "speed_factor": speed_factor,
        "cycles_per_repeat": cycles,
        "repeats": repeats,
        "timestep_s": cell.model.opt.timestep,
        "raw_step_us": raw_med,
        "twin_step_us": twin_med,
        "overhead_pct": (twin_med / raw_med - 1.0) * 100.0,
        "wall_s_per_moving_sim_s": statistics.median(moving_wall_per_sim),
        "realtime_factor": statistics.median(rtf),
        "cycle_wall_s": statistics.median(cycle_wall),
    }


def run_line_bench(days: int = 20, seed: int = 0) -> dict:
    """Wall time of one simulated day (3 x 8 h) on the calibrated backend [s],
    median over ``days`` one-day runs, for the static and feedback controllers;
    with the raw ``mj_step`` rate of cell.xml at rest measured in the same run as
    the machine's yardstick."""
    from twin.config import load_config
    from twin.control import FeedbackController, StaticController
    from twin.line import Line
    from twin.robot.backends import CalibratedBackend

    cfg = load_config()
    backend = CalibratedBackend(cfg)
    out: dict = {"days": days}
    for controller in (StaticController(), FeedbackController(cfg, backend.table)):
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


def print_bench(result: dict, kind: str) -> None:
    """Print the figures of ``twin bench`` (``kind`` "cell"), ``--line`` ("line") or ``--rl`` ("rl")."""
    if kind == "rl":
        for key, value in result.items():
            print(f"{key}: {value:.1f}" if isinstance(value, float) else f"{key}: {value}")
        if result["sb3_cartpole_steps_per_s"] is None:
            print("(install the bench extra, pip install -e '.[bench]', to time Stable-Baselines3 beside it)")
    elif kind == "line":
        for name in ("static", "feedback"):
            r = result[name]
            print(f"calibrated line, {name:8s}: {r['day_wall_s'] * 1000:.1f} ms wall per simulated day "
                  f"({r['decisions_per_day']:.0f} robot cycles a day; median of {result['days']} days)")
        print(f"raw mj_step of cell.xml at rest, same run: {result['raw_idle_step_us']:.2f} us")
    else:
        print(f"raw mj_step of cell.xml (same steps, replayed): {result['raw_step_us']:.2f} us/step (median)")
        print(f"twin while the arm moves:                       {result['twin_step_us']:.2f} us/step "
              f"({result['overhead_pct']:+.1f}% over raw)")
        print(f"twin wall time per simulated second of motion:  {result['wall_s_per_moving_sim_s'] * 1000:.2f} ms")
        print(f"full cycle at SF 1: {result['cycle_wall_s']:.3f} s wall, "
              f"{result['realtime_factor']:.0f}x real time")
