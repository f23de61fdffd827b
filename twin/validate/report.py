"""``twin validate``'s human-readable report of the comparison (the JSON object of :func:`validate`)."""

from __future__ import annotations

__all__ = ["print_validation"]


def print_validation(result: dict) -> None:
    """Print the comparison of ``twin validate`` (station by station, takt, fallbacks, drops)."""
    print(f"{result['format']} log, {result['rows']} rows; tolerance {result['tolerance_pct']:.1f}%")
    for name, s in result["stations"].items():
        print(f"  {name:>10}: n {s['n']:>6}  real mean {s['real_mean_s']:7.2f} s (median {s['real_median_s']:.2f}, "
              f"p5 {s['real_p5_s']:.2f}, p95 {s['real_p95_s']:.2f})  twin mean {s['twin_mean_s']:7.2f} s "
              f"(median {s['twin_median_s']:.2f}, p5 {s['twin_p5_s']:.2f}, p95 {s['twin_p95_s']:.2f})  "
              f"bias {s['bias_pct']:+.2f}%  MAPE {s['mape_pct']:.2f}%  KS {s['ks']:.3f}  "
              f"{'PASS' if s['pass'] else 'FAIL'}")
    t = result["takt"]
    print(f"  takt {t['takt_s']:.1f} s ({t['demand_per_h']:.0f}/h): real {t['real_throughput_per_h']:.1f}/h, "
          f"twin {t['twin_throughput_per_h']:.1f}/h over {t['available_h']:.1f} h")
    for f in result["fallbacks"]:
        print(f"  fallback: {f}")
    d = result["dropped"]
    if any(d["stoppages"].values()) or d["rows_of_unmapped_stations"]:
        print(f"  dropped: stoppages {d['stoppages']}, {d['rows_of_unmapped_stations']} rows of unmapped "
              f"stations {d['unmapped_stations']}")
    print("PASS" if result["pass"] else "FAIL")
