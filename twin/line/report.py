"""The line's results in the shape ``twin simulate --json`` prints."""

from __future__ import annotations

from twin.line.sim import Line

__all__ = ["line_report", "breakdown"]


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
