"""``twin tune feedback``: the feedback controller's gains and buffer target, tuned by a grid
search on training seeds, so that learned agents are measured against a fair classical rival.

Every point of :data:`GRID` (buffer target x buffer gain x CT filter) runs the line for
``weeks`` on each of ``seeds`` training seeds (``TRAIN_SEED_BASE`` + k, never the held-out
evaluation seeds 0, 1, ... of ``twin evaluate --seeds``), one Ray job per (point, seed)
(:func:`twin.parallel.map_jobs`). The point with the lowest mean cost per good product wins
(ties: more good products). The result is a controller folder:

* ``controller.toml``: ``kind = "feedback"``, the winning ``[feedback]`` keys, and what it
  was tuned on (config file, seeds, weeks, its mean cost and good products);
* ``tuning.csv``: every grid point's mean cost per good product, good products and idle.

Such a folder is a controller spec (:mod:`twin.control.tuned` loads it); ``feedback-tuned``
names the shipped one, ``policies/feedback-tuned`` (tuned on ``twin/configs/realistic.toml``).
"""

from __future__ import annotations

import csv
import io
import itertools
from pathlib import Path

from twin.control.tuned import CONTROLLER_FILE

__all__ = ["GRID", "BREAKS_GRID", "GRIDS", "TRAIN_SEED_BASE", "tune_feedback"]

GRID = {
    "buffer_target": (1.0, 2.0, 3.0, 5.0, 7.0, 9.0),
    "buffer_gain": (0.03, 0.08, 0.15, 0.3, 0.5, 1.0, 2.0),
    "ct_filter": (0.2, 0.5),
}
"""The searched values of the ``[feedback]`` keys (84 points). The first search (30 points,
targets up to 7, gains up to 0.15) chose gain 0.15, its edge; the grid was widened so that
the rival's optimum lies inside it."""
BREAKS_GRID = {
    "buffer_target": (5.0, 7.0, 9.0),
    "break_target": (0.0, 2.0),
    "break_lead_min": (10.0, 20.0, 30.0),
    "buffer_gain": (0.3, 1.0),
    "ct_filter": (0.5,),
}
"""``twin tune feedback-breaks``: the feedback told the break schedule (``feedback.break_lead_min``,
``feedback.break_target``; 36 points). Not the rival: the reference for what anticipating the
breaks is worth, which a learner that sees only the clock would have to find."""
GRIDS = {"feedback": GRID, "feedback-breaks": BREAKS_GRID}
TUNING_FILES = (CONTROLLER_FILE, "tuning.csv")
"""What a tuning writes; an --out holding either is refused unless --force."""
TRAIN_SEED_BASE = 1000
"""The tuning's first seed; evaluation's held-out seeds start at 0."""


def _job(job: tuple) -> dict:
    from twin.experiments.evaluate import seed_job

    data, backend_name, seed, days, point = job
    data = {**data, "feedback": {**data["feedback"], **point}}
    return seed_job((data, backend_name, "feedback", seed, days, ()))


def tune_feedback(cfg, out: Path, seeds: int = 3, weeks: int = 1, backend_name: str = "calibrated",
                  config_name: str = "", force: bool = False, progress: bool = True, grid: dict | None = None) -> dict:
    """Search ``grid`` (default :data:`GRID`; module docstring); writes ``out/controller.toml``
    and ``out/tuning.csv`` and returns the winning point with its scores. ``out`` is guarded
    as ``twin train --out`` is (:func:`twin.io.output_folder`)."""
    from twin.errors import check_count
    from twin.io import output_folder

    grid = GRID if grid is None else grid
    seeds, weeks = check_count(seeds, "--seeds"), check_count(weeks, "--weeks")
    with output_folder(out, "--out", TUNING_FILES, force, "a tuned controller", "another twin tune") as folder:
        return _tune_into(cfg, folder, seeds, weeks, backend_name, config_name, progress, grid)


def _tune_into(cfg, out: Path, seeds: int, weeks: int, backend_name: str, config_name: str, progress: bool,
               grid: dict) -> dict:
    import tomli_w

    from twin.config import config_to_dict
    from twin.io import write_text_atomic
    from twin.parallel import map_jobs
    from twin.progress import bar
    from twin.robot.backends import cycle_table, make_backend

    make_backend(backend_name, cfg, table=cycle_table(cfg))  # any sweep the workers need, once, here
    points = [dict(zip(grid, values)) for values in itertools.product(*grid.values())]
    data, days = config_to_dict(cfg), weeks * len(cfg.line.working_days)
    jobs = [(data, backend_name, TRAIN_SEED_BASE + k, days, p) for p in points for k in range(seeds)]
    runs = []
    with bar(len(jobs), "tune feedback", unit="run", progress=progress) as b:
        for r in map_jobs(_job, jobs):
            runs.append(r)
            b.update(1)
    rows = []
    for i, p in enumerate(points):
        mine = runs[i * seeds:(i + 1) * seeds]
        costs = [r["cost_per_good_product"] for r in mine]
        cost = sum(costs) / seeds if all(c is not None for c in costs) else float("inf")
        rows.append({**p, "cost_per_good_product": cost,
                     "good_products": sum(r["good_products"] for r in mine) / seeds,
                     "idle_s": sum(r["idle_s"] for r in mine) / seeds})
    best = min(rows, key=lambda r: (r["cost_per_good_product"], -r["good_products"]))
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(rows[0]))
    w.writeheader()
    w.writerows(rows)
    write_text_atomic(out / "tuning.csv", buf.getvalue())
    doc = {"kind": "feedback", "feedback": {k: best[k] for k in grid},
           "tuned_on": {"config": config_name or "<defaults>", "cell": Path(cfg.cell).name, "backend": backend_name,
                        "seeds": [TRAIN_SEED_BASE + k for k in range(seeds)], "weeks": weeks,
                        "cost_per_good_product": best["cost_per_good_product"],
                        "good_products": best["good_products"], "idle_s": best["idle_s"]}}
    write_text_atomic(out / CONTROLLER_FILE, "# Made by `twin tune feedback`; the [feedback] keys of the config.\n"
                      + tomli_w.dumps(doc))
    return {"best": best, "points": len(points), "out": str(out)}

