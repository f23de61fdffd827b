"""``twin bench --parallel``: what Ray costs and gives on this machine.

* ``ray_start_s``: wall time to start a local Ray (or join the cluster) [s];
* ``sweep_serial_s``, ``sweep_ray1_s``, ``sweep_ray2_s``: one physics sweep of the
  calibrated table's speed grid (:func:`twin.robot.table.speed_grid`, ``seeds``
  cycles per speed) in this process, and on Ray with 1 and with 2 workers [s];
  ``sweep_speedup`` is ray1 / ray2;
* ``decisions_per_s``: physics-backed environment decisions per second with
  ``N`` = 1 and 2 environment copies on Ray actors (:mod:`twin.env.workers`) and
  under Gymnasium's ``AsyncVectorEnv`` (one decision = one robot cycle in MuJoCo).

Ray's worker processes import the twin on their first job, which the 1-worker
sweep pays; the sweeps run after a warm-up job on every worker so that neither
sweep pays it.
"""

from __future__ import annotations

import os
import time

import numpy as np

__all__ = ["run_parallel_bench"]


def _warm(_: int) -> int:
    import twin.robot.physics  # noqa: F401  (the import a sweep job pays once per worker)

    return os.getpid()


def _decisions_per_s(envs, n: int, decisions: int) -> float:
    for k in range(n):
        envs.reset(k, k)
    t0 = time.perf_counter()
    for _ in range(decisions):
        envs.step({k: 1 for k in range(n)})
    return decisions * n / (time.perf_counter() - t0)


def _gym_decisions_per_s(n: int, decisions: int) -> float:
    import gymnasium

    def make(seed: int):
        return lambda: gymnasium.make("twin.env:twin/Default-v1", backend="physics", seed=seed)

    envs = gymnasium.vector.AsyncVectorEnv([make(k) for k in range(n)], context="spawn")
    try:
        envs.reset(options={"episode": 0})
        envs.step(np.ones(n, dtype=int))  # the first cycle builds each worker's path caches
        t0 = time.perf_counter()
        for _ in range(decisions):
            envs.step(np.ones(n, dtype=int))
        return decisions * n / (time.perf_counter() - t0)
    finally:
        envs.close()


def run_parallel_bench(seeds: int = 2, decisions: int = 8) -> dict:
    """Run the benchmark; returns the figures as a dict (see the module docstring)."""
    from twin import parallel
    from twin.config import load_config
    from twin.env.workers import RayEnvs
    from twin.cell.spec import load_cell
    from twin.motion.params import MotionParams
    from twin.robot.table import CycleTable, speed_grid

    cell = load_cell()
    grid = speed_grid(MotionParams.of(cell))
    parallel.shutdown()
    t0 = time.perf_counter()
    list(parallel.map_jobs(_warm, [0, 1], workers=2))
    out: dict = {"ray_start_s": parallel.start_seconds(), "ray_start_first_jobs_s": time.perf_counter() - t0,
                 "cpus": os.cpu_count(), "speeds": len(grid), "seeds_per_speed": seeds}
    list(parallel.map_jobs(_warm, list(range(8)), workers=2))
    t0 = time.perf_counter()
    CycleTable.build(cell, speeds=grid, seeds=seeds, serial=True)
    out["sweep_serial_s"] = time.perf_counter() - t0
    for workers in (1, 2):
        t0 = time.perf_counter()
        CycleTable.build(cell, speeds=grid, seeds=seeds, workers=workers)
        out[f"sweep_ray{workers}_s"] = time.perf_counter() - t0
    out["sweep_speedup"] = out["sweep_ray1_s"] / out["sweep_ray2_s"]
    cfg = load_config()
    rates: dict = {}
    for n in (1, 2):
        envs = RayEnvs(cfg, "physics", 0, n)
        try:
            _decisions_per_s(envs, n, 1)  # warm-up: path caches
            rates[f"ray_n{n}"] = _decisions_per_s(envs, n, decisions)
        finally:
            envs.close()
        rates[f"async_vector_env_n{n}"] = _gym_decisions_per_s(n, decisions)
    out["decisions_per_s"] = rates
    return out
