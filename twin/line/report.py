"""The line's results in the shape ``twin simulate --json`` prints.

The robot cell's consequences are reported in the units manufacturing uses,
for the robot cell as the work unit (ISO 22400-2):

* ``good_products``: good products the robot cell made (robot cycles less scrapped);
* ``first_pass_yield`` = good products / robot cycles (no rework: a defect is scrapped);
* ``energy_kwh``: the robot cell's electrical energy, blocked waits included;
  ``energy_per_good_product_wh`` = energy / good products;
* ``defects``: defect class -> scrapped products;
* ``oee``: availability = APT / PBT, performance = PRI x PQ / APT,
  quality = GQ / PQ, oee = their product; PBT (planned busy time) is the
  shift's time in the run, APT (actual production time) PBT less the robot's
  blocked and starved time, PQ the robot cycles, GQ the good products. PRI
  (planned run time per item) is the fastest the cell can make an item
  (:func:`ideal_cycle_times`): for a good product the fastest good cycle the
  physics sweep of the calibrated table measured over the cell's whole SF range
  (0.5 .. 3.0), cure included; for a scrapped one the fastest scrapped cycle (a
  reject skips the cure and the place). So PRI x PQ is PRI_good x GQ + PRI_scrap
  x (PQ - GQ). Performance divides it by the working time of the PQ cycles (APT
  as those cycles spent it: a cycle is booked whole to the shift it starts in,
  though it may end in the next), so, no cycle being shorter than its PRI,
  performance is at most 1. All fractions.
"""

from __future__ import annotations

from twin.line.sim import Line, ShiftTotals
from twin.robot.backends import motion_params
from twin.robot.quality import DEFECT_CLASSES

__all__ = ["line_report", "breakdown", "print_simulation", "consequences", "cost_per_good_product",
           "ideal_cycle_times"]


def ideal_cycle_times(backend, waits_s: tuple[float, ...]) -> tuple[float, float]:
    """(PRI of a good product, PRI of a scrapped one) [s]: the fastest good and the fastest
    scrapped cycle in the backend's swept table (:class:`twin.robot.table.CycleTable`, every
    SF of the cell's range and every seed), as the line books a cycle's working time: its
    phases and the routine's waits it ran (``waits_s`` [s], in order: a good one and a reject
    in the place ran them all; the default cell's one wait is its cure). A kind the sweep never
    made gets 0 (no cycle of it is booked either)."""
    import numpy as np

    table = getattr(backend, "table", None)
    if table is None:
        table = getattr(backend, "_table", None)  # the physics backend's (and a recording of it)
    if table is None:  # a backend without a swept table: its expected cycle at the process window's edge
        return backend.expected_cycle_time(backend.window_edge_sf), 0.0
    scrapped = table.scrapped > 0.5
    waited = np.concatenate([[0.0], np.cumsum(np.asarray(waits_s, float))])
    ct = table.pre_s + waited[np.minimum(table.waits_run, len(waits_s))] + table.place_s
    good = ct[~scrapped]
    bad = ct[scrapped]
    return (float(good.min()) if good.size else 0.0), (float(bad.min()) if bad.size else 0.0)


def consequences(cycles: int, scrapped: int, energy_j: float, defects: dict, planned_s: float,
                 robot_idle_s: float, ideal_ct_s: float | tuple[float, float],
                 working_s: float | None = None) -> dict:
    """The consequence keys of a shift or a run (module docstring); ``ideal_ct_s`` is PRI
    [s], or (PRI of a good product, PRI of a scrapped one) as :func:`ideal_cycle_times` gives;
    ``working_s`` the working time of the ``cycles`` [s] (None: APT)."""
    good = cycles - scrapped
    apt = max(planned_s - robot_idle_s, 0.0)
    availability = apt / planned_s if planned_s > 0 else 0.0
    pri_good, pri_scrap = ideal_ct_s if isinstance(ideal_ct_s, tuple) else (ideal_ct_s, ideal_ct_s)
    spent = apt if working_s is None else working_s
    performance = (pri_good * good + pri_scrap * scrapped) / spent if spent > 0 else 0.0
    quality = good / cycles if cycles else 0.0
    return {
        "good_products": good,
        "energy_kwh": energy_j / 3.6e6,
        "energy_per_good_product_wh": energy_j / 3600.0 / good if good else None,
        "defects": {c: int(defects.get(c, 0)) for c in DEFECT_CLASSES},
        "first_pass_yield": quality if cycles else None,
        "oee": {"availability": availability, "performance": performance, "quality": quality,
                "oee": availability * performance * quality},
    }


def cost_per_good_product(totals: dict, cost) -> float | None:
    """(energy x its price + robot idle x its rate + operator idle x theirs + scrapped x
    material) / good products [EUR], from a run's ``totals`` and a
    :class:`twin.config.CostConfig`; None without a good product."""
    good = totals["good_products"]
    if not good:
        return None
    spent = (totals["energy_kwh"] * cost.energy_eur_per_kwh
             + totals["robot_idle_s"] / 3600.0 * cost.robot_idle_eur_per_h
             + totals["human_idle_s"] / 3600.0 * cost.operator_idle_eur_per_h
             + totals["scrapped"] * cost.scrap_eur_per_part)
    return spent / good


def safety(slowdown_s: float, stops: int, slowed: int, min_sep: float | None, operator_wait_s: float = 0.0) -> dict:
    """The shared zone's keys of a shift or a run: seconds the safety function added to the
    robot's cycles, protective stops, robot cycles slowed, smallest separation [m] (None with
    safety off), and the seconds the operator lost giving way to the arm."""
    return {"safety_slowdown_s": slowdown_s, "protective_stops": stops, "slowed_cycles": slowed,
            "min_separation_m": min_sep, "operator_wait_s": operator_wait_s}


def _counts(t: ShiftTotals) -> dict:
    return {"products": t.products, "scrapped": t.scrapped, "robot_idle_s": t.robot_idle_s,
            "human_idle_s": t.human_idle_s, "robot_starved_s": t.robot_starved_s, "human_break_s": t.human_break_s}


def _consequences_of(t: ShiftTotals, planned_s: float, ideal_ct) -> dict:
    return consequences(t.robot_cycles, t.scrapped, t.energy_j, t.defects, planned_s, t.robot_idle_s, ideal_ct,
                        t.robot_ct_sum)


def _safety_of(t: ShiftTotals) -> dict:
    return safety(t.safety_slowdown_s, t.protective_stops, t.slowed_cycles, t.min_separation_m, t.operator_wait_s)


def line_report(line: Line) -> dict:
    """``{"days": [...], "totals": {...}}`` for a finished (or partial) run.

    Per shift: products (finished by the human), scrapped (by the robot), robot
    and human idle [s] (robot: blocked by a full buffer or starved by an upstream
    stoppage, ``robot_starved_s`` of it; human: starved, scheduled breaks apart in
    ``human_break_s``), mean robot and human cycle times [s] (working time), and
    the robot cell's consequences (:func:`consequences`).
    """
    days = []
    run, planned_s = ShiftTotals(), 0.0
    ideal_ct = ideal_cycle_times(line.backend, motion_params(line.cfg).waits_s)
    n_shifts = line.days * line.calendar.shifts_per_day
    for index in range(n_shifts):
        slot = line.calendar.shift(index)
        if slot.shift == 0:
            days.append({"weekday": slot.weekday_name, "shift_order": slot.shift_order, "shifts": []})
        t = line.shifts.get(index) or ShiftTotals()
        planned = max(0.0, min(slot.end_s, line.horizon) - slot.start_s)
        planned_s += planned
        run.add(t)
        days[-1]["shifts"].append({
            "shift": slot.shift_name,
            "operator": slot.operator_id,
            **_counts(t),
            "mean_robot_ct_s": t.robot_ct_sum / t.robot_cycles if t.robot_cycles else None,
            "mean_human_ct_s": t.human_ct_sum / t.human_cycles if t.human_cycles else None,
            **_consequences_of(t, planned, ideal_ct),
            **_safety_of(t),
        })
    totals = {**_counts(run), "idle_s": run.robot_idle_s + run.human_idle_s,
              **_consequences_of(run, planned_s, ideal_ct), **_safety_of(run)}
    return {"days": days, "totals": totals}


def breakdown(report: dict) -> dict:
    """Products and idle per weekday and per shift order, summed over the run's days
    (the paper's Fig. 9 view)."""
    out: dict[str, dict] = {"by_weekday": {}, "by_shift_order": {}}
    for day in report["days"]:
        for key, group in (("by_weekday", day["weekday"]), ("by_shift_order", day["shift_order"])):
            agg = out[key].setdefault(group, {"days": 0, "products": 0, "robot_idle_s": 0.0, "human_idle_s": 0.0})
            agg["days"] += 1
            for s in day["shifts"]:
                agg["products"] += s["products"]
                agg["robot_idle_s"] += s["robot_idle_s"]
                agg["human_idle_s"] += s["human_idle_s"]
    return out


def print_simulation(out: dict, days: int, seed: int) -> None:
    """Print ``twin simulate``'s table: one row per shift, per-group breakdowns, totals."""
    print(f"policy {out['policy']}, backend {out['backend']}, {days} day(s), seed {seed}")
    print(f"{'day':>4} {'weekday':>7} {'order':>5} {'shift':>6} {'op':>2} {'products':>8} {'scrap':>5} "
          f"{'robot idle s':>12} {'human idle s':>12} {'robot CT':>8} {'human CT':>8} {'kWh':>6} {'Wh/good':>7} "
          f"{'FPY':>6} {'OEE':>6}")
    for d, day in enumerate(out["days"], 1):
        for s in day["shifts"]:
            rct = f"{s['mean_robot_ct_s']:.2f}" if s["mean_robot_ct_s"] is not None else "-"
            hct = f"{s['mean_human_ct_s']:.2f}" if s["mean_human_ct_s"] is not None else "-"
            print(f"{d:>4} {day['weekday']:>7} {day['shift_order']:>5} {s['shift']:>6} {s['operator']:>2} "
                  f"{s['products']:>8} {s['scrapped']:>5} {s['robot_idle_s']:>12.1f} {s['human_idle_s']:>12.1f} "
                  f"{rct:>8} {hct:>8} {s['energy_kwh']:>6.2f} {_wh(s):>7} {_pct(s['first_pass_yield']):>6} "
                  f"{_pct(s['oee']['oee']):>6}")
    if days > 1:
        groups = breakdown(out)
        for key, title in (("by_weekday", "weekday"), ("by_shift_order", "shift order")):
            print(f"per {title}:")
            for name, g in groups[key].items():
                print(f"  {name:>6}: {g['days']} day(s), {g['products']} products, "
                      f"robot idle {g['robot_idle_s']:.0f} s, human idle {g['human_idle_s']:.0f} s")
    t = out["totals"]
    print(f"totals: {t['products']} products, {t['scrapped']} scrapped, robot idle {t['robot_idle_s']:.1f} s, "
          f"human idle {t['human_idle_s']:.1f} s, idle {t['idle_s']:.1f} s; {out['wall_s']:.3f} s wall")
    defects = ", ".join(f"{c} {n}" for c, n in t["defects"].items() if n) or "none"
    oee = t["oee"]
    print(f"robot cell: {t['good_products']} good products, first-pass yield {_pct(t['first_pass_yield'])}, "
          f"{t['energy_kwh']:.3f} kWh, {_wh(t)} Wh per good product; defects: {defects}; "
          f"OEE {_pct(oee['oee'])} (availability {_pct(oee['availability'])}, performance "
          f"{_pct(oee['performance'])}, quality {_pct(oee['quality'])})")


def _pct(x) -> str:
    return "-" if x is None else f"{100 * x:.1f}%"


def _wh(row: dict) -> str:
    x = row["energy_per_good_product_wh"]
    return "-" if x is None else f"{x:.2f}"
