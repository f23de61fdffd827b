"""Physics audits of training on the calibrated backend: how far the surrogate drifts from the
physics under the policy being learnt.

Every ``rl.audit_every`` episodes, ``twin train`` runs its current greedy policy for one shift
(the shift after the episode's day, from the same seed) on the calibrated backend and on the
physics backend, and compares what the robot cell did there, per robot cycle:

* ``audit_ct_drift``: mean cycle time, calibrated / physics - 1;
* ``audit_energy_drift``: energy per cycle, calibrated / physics - 1;
* ``audit_defect_drift``: scrap rate, calibrated - physics (a fraction of cycles);
* ``audit_safety_drift``: the safety function's seconds per cycle, calibrated - physics,
  over the physics' mean cycle time.

The two runs follow the same policy but not the same decisions (each backend's cycle times
feed the observations), so these are the drifts of the shift's statistics, which is what a
surrogate must get right for training on it to transfer. A drift beyond ``rl.audit_tolerance``
(in absolute value) is printed as a warning on stderr. One audit costs one shift of physics
(an 8 h shift: ~570 robot cycles, about 3 min here).
"""

from __future__ import annotations

import numpy as np

__all__ = ["AUDIT_COLUMNS", "audit_shift"]

AUDIT_COLUMNS = ("audit_ct_drift", "audit_energy_drift", "audit_defect_drift", "audit_safety_drift")


def _shift_stats(cfg, backend, controller, seed: int, episode: int) -> dict:
    from twin.human.calendar import Calendar
    from twin.line import Line

    line = Line(cfg, backend, np.random.default_rng([seed, episode, 1]), trace=False,
                horizon_s=float(Calendar(cfg.line).lengths_s[0]))
    controller.reset()
    line.run(controller)
    shifts = list(line.shifts.values())
    cycles = sum(s.robot_cycles for s in shifts)
    if not cycles:
        return {"cycles": 0}
    return {"cycles": cycles, "ct": sum(s.robot_ct_sum for s in shifts) / cycles,
            "energy": sum(s.energy_j for s in shifts) / cycles,
            "scrap": sum(s.scrapped for s in shifts) / cycles,
            "safety": sum(s.safety_slowdown_s for s in shifts) / cycles}


def audit_shift(cfg, calibrated, physics, controller, seed: int, episode: int) -> dict:
    """The drifts of :data:`AUDIT_COLUMNS` (module docstring) for one shift; NaN where the
    physics ran no cycle."""
    cal = _shift_stats(cfg, calibrated, controller, seed, episode)
    phy = _shift_stats(cfg, physics, controller, seed, episode)
    if not phy["cycles"] or not cal["cycles"]:
        return {c: float("nan") for c in AUDIT_COLUMNS}
    return {"audit_ct_drift": cal["ct"] / phy["ct"] - 1.0,
            "audit_energy_drift": cal["energy"] / phy["energy"] - 1.0 if phy["energy"] else float("nan"),
            "audit_defect_drift": cal["scrap"] - phy["scrap"],
            "audit_safety_drift": (cal["safety"] - phy["safety"]) / phy["ct"]}
