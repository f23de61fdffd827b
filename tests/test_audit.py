"""Physics audits of calibrated training: every rl.audit_every episodes the greedy policy runs
one shift on both backends, the drifts go into metrics.csv, a drift past the tolerance warns,
and the audits change nothing else (the same run without them, and a resume, agree)."""

import csv
import math

import pytest

from twin.config import load_config
from twin.experiments.audit import AUDIT_COLUMNS
from twin.experiments.train import METRICS_HEADER, train

SHORT = {"line": {"shift_hours": 0.25}, "dqn": {"episodes": 3, "checkpoint_every": 1, "batch_size": 8,
                                                "target_sync": 20}}


def _rows(path):
    with open(path, encoding="utf-8") as f:
        return list(csv.DictReader(f))


@pytest.mark.slow
def test_audits_log_small_drifts_and_change_nothing_else(tmp_path, capfd) -> None:
    audited = load_config(overrides={**SHORT, "rl": {"audit_every": 2}})
    plain = load_config(overrides=SHORT)
    train(audited, tmp_path / "a", seed=1, progress=False)
    train(plain, tmp_path / "p", seed=1, progress=False)
    rows, base = _rows(tmp_path / "a" / "metrics.csv"), _rows(tmp_path / "p" / "metrics.csv")
    assert list(rows[0]) == list(METRICS_HEADER + AUDIT_COLUMNS) and list(base[0]) == list(METRICS_HEADER)
    for r, b in zip(rows, base):
        assert all(r[k] == b[k] for k in METRICS_HEADER if k != "wall_s")
    assert [bool(r["audit_ct_drift"]) for r in rows] == [False, True, False]  # after episode 1 (the 2nd)
    drift = {c: float(rows[1][c]) for c in AUDIT_COLUMNS}
    assert all(math.isfinite(v) for v in drift.values())
    # the surrogate is the physics' within a few per cent on a quarter-hour shift
    assert abs(drift["audit_ct_drift"]) < 0.03 and abs(drift["audit_energy_drift"]) < 0.03
    assert abs(drift["audit_defect_drift"]) <= 0.1


@pytest.mark.slow
def test_a_drift_past_the_tolerance_warns_and_a_resumed_run_keeps_its_audits(tmp_path, capfd) -> None:
    cfg = load_config(overrides={**SHORT, "rl": {"audit_every": 1, "audit_tolerance": 1e-9}})
    run = tmp_path / "run"
    train(cfg, run, seed=2, progress=False, stop_after=1)
    assert "the physics audit after episode 0" in capfd.readouterr().err
    first = _rows(run / "metrics.csv")
    train(cfg, run, seed=2, progress=False, resume=True)
    rows = _rows(run / "metrics.csv")
    assert len(rows) == 3 and rows[0]["audit_ct_drift"] == first[0]["audit_ct_drift"]
    assert all(r["audit_ct_drift"] for r in rows)


def test_bad_audit_settings_are_refused() -> None:
    from twin.errors import TwinError

    with pytest.raises(TwinError, match="audit_every"):
        load_config(overrides={"rl": {"audit_every": -1}})
    with pytest.raises(TwinError, match="audit_tolerance"):
        load_config(overrides={"rl": {"audit_tolerance": 0.0}})
