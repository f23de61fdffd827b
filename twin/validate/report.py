"""``twin validate``'s human-readable report of the comparison (the JSON object of :func:`validate`)."""

from __future__ import annotations

__all__ = ["print_validation"]


def _row(name: str, s: dict, unit: str, key: str, digits: int) -> str:
    """One station's comparison: n, real and twin mean / median / p5 / p95 in ``unit``
    (the result's keys end in ``key``), bias, MAPE, KS, pass."""
    f = f".{digits}f"
    mape = f"{s['mape_pct']:.2f}%" if s["mape_pct"] is not None else "undefined (all readings 0)"
    return (f"  {name:>10}: n {s['n']:>6}  real mean {s['real_mean' + key]:7{f}} {unit} (median "
            f"{s['real_median' + key]:{f}}, p5 {s['real_p5' + key]:{f}}, p95 {s['real_p95' + key]:{f}})  twin mean "
            f"{s['twin_mean' + key]:7{f}} {unit} (median {s['twin_median' + key]:{f}}, p5 {s['twin_p5' + key]:{f}}, "
            f"p95 {s['twin_p95' + key]:{f}})  bias {s['bias_pct']:+.2f}%  MAPE {mape}  KS {s['ks']:.3f}  "
            f"{'PASS' if s['pass'] else 'FAIL'}")


def print_validation(result: dict) -> None:
    """Print the comparison of ``twin validate`` (station by station, energy, takt, fallbacks, drops)."""
    print(f"{result['format']} log, {result['rows']} rows; tolerance {result['tolerance_pct']:.1f}%")
    for name, s in result["stations"].items():
        print(_row(name, s, "s", "_s", 2))
        if s.get("finding"):
            print(f"  {'':>10}  {s['finding']}")
    e = result.get("energy")
    if e is not None:
        for name, s in e["stations"].items():
            print(_row(f"{name} Wh", s, "Wh", "_wh", 3))
        others = (f"; {e['readings_of_other_stations']} readings of other stations not compared (the twin "
                  "meters the robot cell only)" if e["readings_of_other_stations"] else "")
        print(f"  energy ({e['column']}): {e['compared']} of {e['robot_rows']} robot rows compared, "
              f"{e['robot_rows_without_energy']} without a reading{others}")
        idle = e.get("idle_before")
        if idle and idle["cycles_after_idle"]:
            how = ("included in the twin's readings (--energy-booking since_previous)" if idle["included"] else
                   "left out (--energy-booking cycle: each reading its own cycle only)")
            print(f"  energy: the robot's idle between cycles, {idle['seconds']:.0f} s before "
                  f"{idle['cycles_after_idle']} cycles (stoppages, breaks), {idle['wh_per_cycle']:.3f} Wh a cycle "
                  f"at standby and holding power, is {how}")
    sf = result.get("safety")
    if sf and sf["replayed"]:
        scaled = (f", its table read for {sf['table_time_scale_ratio']:.4g} x the swept time scale"
                  if abs(sf["table_time_scale_ratio"] - 1.0) > 1e-9 else "")
        print(f"  safety replayed from the log's timelines{scaled}: the twin's arm loses "
              f"{sf['robot_lost_s_mean']:.2f} s a cycle ({sf['protective_stops']} protective stops), its operator "
              f"gives way {sf['human_wait_s_mean']:.2f} s a cycle")
    t = result["takt"]
    print(f"  takt {t['takt_s']:.1f} s ({t['demand_per_h']:.0f}/h): real {t['real_throughput_per_h']:.1f}/h, "
          f"twin {t['twin_throughput_per_h']:.1f}/h over {t['available_h']:.1f} h")
    labels = result.get("shift_labels")
    if labels is not None and labels["straddling"]:
        print(f"  shift labels (--shift-by {labels['rule']}): {labels['straddling']} cycles straddle a shift change, "
              f"{labels['labelled_by_end']} of them labelled with the shift they end in")
    for f in result["fallbacks"]:
        print(f"  fallback: {f}")
    d = result["dropped"]
    if any(d["stoppages"].values()) or d["rows_of_unmapped_stations"]:
        print(f"  dropped: stoppages {d['stoppages']}, {d['rows_of_unmapped_stations']} rows of unmapped "
              f"stations {d['unmapped_stations']}")
    print("PASS" if result["pass"] else "FAIL")
