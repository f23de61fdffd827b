"""The line's results in the shape ``twin simulate --json`` prints."""

from __future__ import annotations

from twin.line.sim import Line

__all__ = ["line_report", "breakdown", "print_simulation"]


def line_report(line: Line) -> dict:
    """``{"days": [...], "totals": {...}}`` for a finished (or partial) run.

    Per shift: products (finished by the human), scrapped (by the robot), robot
    and human idle [s], mean robot and human cycle times [s] (working time).
    """
    days = []
    totals = {"products": 0, "scrapped": 0, "robot_idle_s": 0.0, "human_idle_s": 0.0}
    n_shifts = line.days * 3
    for index in range(n_shifts):
        slot = line.calendar.shift(index)
        if slot.shift == 0:
            days.append({"weekday": slot.weekday_name, "shift_order": slot.shift_order, "shifts": []})
        t = line.shifts.get(index)
        products = t.products if t else 0
        scrapped = t.scrapped if t else 0
        robot_idle = t.robot_idle_s if t else 0.0
        human_idle = t.human_idle_s if t else 0.0
        days[-1]["shifts"].append({
            "shift": slot.shift_name,
            "operator": slot.operator_id,
            "products": products,
            "scrapped": scrapped,
            "robot_idle_s": robot_idle,
            "human_idle_s": human_idle,
            "mean_robot_ct_s": t.robot_ct_sum / t.robot_cycles if t and t.robot_cycles else None,
            "mean_human_ct_s": t.human_ct_sum / t.human_cycles if t and t.human_cycles else None,
        })
        totals["products"] += products
        totals["scrapped"] += scrapped
        totals["robot_idle_s"] += robot_idle
        totals["human_idle_s"] += human_idle
    totals["idle_s"] = totals["robot_idle_s"] + totals["human_idle_s"]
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
          f"{'robot idle s':>12} {'human idle s':>12} {'robot CT':>8} {'human CT':>8}")
    for d, day in enumerate(out["days"], 1):
        for s in day["shifts"]:
            rct = f"{s['mean_robot_ct_s']:.2f}" if s["mean_robot_ct_s"] is not None else "-"
            hct = f"{s['mean_human_ct_s']:.2f}" if s["mean_human_ct_s"] is not None else "-"
            print(f"{d:>4} {day['weekday']:>7} {day['shift_order']:>5} {s['shift']:>6} {s['operator']:>2} "
                  f"{s['products']:>8} {s['scrapped']:>5} {s['robot_idle_s']:>12.1f} {s['human_idle_s']:>12.1f} "
                  f"{rct:>8} {hct:>8}")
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
