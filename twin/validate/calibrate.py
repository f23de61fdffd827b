"""``twin calibrate``: fit the twin's parameters to a real line's log.

* **Robot**: the nominal motion-time scale. With the time model of
  :class:`~twin.validate.compare.RobotTimeModel`, CT_i - cure - dwell =
  k x m(SF_i), linear in k = time_scale / s0, fitted by least squares; its
  standard error comes from the residuals.
* **Human**, per operator: eq. 4 on a log scale, with the fatigue model the
  config names (``human.fatigue_model``),
  log CT = log base + log SM(shift) + log WM(weekday) + log(1 + (FM_end - 1) x),
  x being the fatigue fraction of :meth:`HumanStation.work_cycle` (linear: the
  elapsed fraction of the shift; recovery: F / F_shift, replayed over the
  log's real work and waits with the config's rates), the fatigue end value
  found by a 1-D search and the rest by least squares. With per-cycle
  variability (``human.variability_cv`` > 0) the base time is the mean's,
  exp(sigma^2 / 2) above the fitted median. Only what the data can identify is
  fitted: shift modifiers with two or more shifts of that operator (midday
  stays the reference), weekday modifiers with two or more weekdays (Wednesday
  the reference), fatigue when the cycles cover at least half of a shift; the
  rest keep the config's values. Standard errors from the least-squares
  covariance (delta method for base times; the curvature of the residual sum
  for fatigue).

A standard error needs at least :data:`MIN_DOF` residual degrees of freedom
(rows less fitted parameters; for the robot's one parameter: 3 rows); with
fewer it is undefined and the :class:`Fit` carries NaN (printed "undefined").

Robot cycles that were scrapped cannot be told from the log, so all robot rows
are fitted; human rows are fitted as working time (a cycles log) or as gaps
(a completions log, where they include starved time: calibrate on cycles).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from twin.config import SHIFTS, WEEKDAYS, Operator, TwinConfig
from twin.errors import TwinError
from twin.validate.compare import Conditions, RobotTimeModel, _Ticker, replay_human
from twin.validate.logs import RealLog

__all__ = ["calibrate", "Fit", "FITTED_FATIGUE_MODELS", "MIN_DOF"]

FITTED_FATIGUE_MODELS = ("linear", "recovery")
"""The ``human.fatigue_model`` values calibrate can fit."""
MIN_DOF = 2
"""Fewest residual degrees of freedom for a standard error."""


@dataclasses.dataclass
class Fit:
    """One fitted value."""

    name: str
    value: float
    stderr: float
    """Standard error; NaN when undefined (too few rows, see :data:`MIN_DOF`)."""
    n: int
    """Rows it was fitted to."""

    def describe(self) -> str:
        """One line: name, value, +- standard error (or "undefined") and n."""
        se = f"{self.stderr:.4f}" if math.isfinite(self.stderr) else "undefined (too few rows)"
        return f"{self.name:<40} {self.value:10.4f} +- {se}  (n = {self.n})"

    def to_dict(self) -> dict:
        """JSON-ready: ``stderr`` None when undefined."""
        return {"name": self.name, "value": self.value,
                "stderr": self.stderr if math.isfinite(self.stderr) else None, "n": self.n}


def _fit_robot(real: np.ndarray, sf: np.ndarray, model: RobotTimeModel, base_scale: float) -> Fit:
    speeds, inverse = np.unique(sf, return_inverse=True)
    motion = np.array([model.motion(float(s)) for s in speeds])[inverse]
    y = real - model.cure - model.dwell
    k = float(np.dot(motion, y) / np.dot(motion, motion))
    resid = y - k * motion
    dof = len(y) - 1
    se = float(np.sqrt(np.dot(resid, resid) / dof / np.dot(motion, motion))) if dof >= MIN_DOF else math.nan
    return Fit("robot.time_scale", k * base_scale, se * base_scale, len(y))


def _fit_operator(op: Operator, ct: np.ndarray, cond: Conditions, rows: np.ndarray, x: np.ndarray,
                  sigma: float) -> tuple[Operator, list[Fit]]:
    """Eq. 4 for ``op`` on its rows ``rows`` (k,) with cycle times ``ct`` (k,) [s] and
    fatigue fractions ``x`` (k,); ``sigma``: the log-scale SD of the variability."""
    p = cond.progress[rows]
    y = np.log(ct)
    fit_fatigue = float(p.max() - p.min()) >= 0.5
    # The two categorical factors of eq. 4, each (label, names, per-row category,
    # configured modifiers, reference category: midday / Wednesday when present).
    factors = []
    for label, labels, column, mods, preferred in (
        ("shift_modifier", SHIFTS, cond.shift[rows], op.shift_modifiers, 1),
        ("weekday_modifier", WEEKDAYS, cond.weekday[rows], op.weekday_modifiers, 2),
    ):
        present = sorted(set(column.tolist()))
        ref = preferred if preferred in present else present[0]
        factors.append((label, labels, column, np.array(mods), present, ref, len(present) >= 2))

    def design(fe: float):
        cols, names = [np.ones(len(y))], ["base"]
        offset = np.log(1.0 + (fe - 1.0) * x)
        for k, (_, _, column, mods, present, ref, fitted) in enumerate(factors):
            if not fitted:  # one category only: keep the config's modifiers
                offset += np.log(mods[column])
                continue
            offset += np.log(mods[ref])
            for c in present:
                if c != ref:
                    cols.append((column == c).astype(float))
                    names.append((k, c))
        return np.column_stack(cols), names, offset

    def solve(fe: float):
        a, names, offset = design(fe)
        beta, *_ = np.linalg.lstsq(a, y - offset, rcond=None)
        resid = y - offset - a @ beta
        return float(resid @ resid), beta, a, names

    fe = op.fatigue_end
    fe_se = math.nan
    if fit_fatigue:
        grid = np.linspace(0.8, 1.6, 321)
        sse = np.array([solve(g)[0] for g in grid])
        j = int(np.argmin(sse))
        fe = float(grid[j])
        dof = len(y) - len(solve(fe)[1]) - 1
        if 0 < j < len(grid) - 1 and dof >= MIN_DOF:
            h = grid[1] - grid[0]
            curvature = (sse[j + 1] - 2 * sse[j] + sse[j - 1]) / h**2
            fe_se = float(np.sqrt(2 * sse[j] / dof / curvature)) if curvature > 0 else math.nan
    sse, beta, a, names = solve(fe)
    dof = len(y) - len(beta) - (1 if fit_fatigue else 0)
    if dof >= MIN_DOF:
        se = np.sqrt(np.diag(sse / dof * np.linalg.pinv(a.T @ a)))
    else:
        se = np.full(len(beta), math.nan)
    base = float(np.exp(beta[0] + 0.5 * sigma * sigma))
    fits = [Fit(f"operator {op.id} base_ct_s", base, base * float(se[0]), len(y))]
    new_mods = [mods.copy() for _, _, _, mods, _, _, _ in factors]
    for (k, c), b, err in zip(names[1:], beta[1:], se[1:]):
        label, labels, column, mods, _, ref, _ = factors[k]
        new_mods[k][c] = mods[ref] * float(np.exp(b))
        fits.append(Fit(f"operator {op.id} {label} {labels[c]}", float(new_mods[k][c]),
                        float(new_mods[k][c] * err), int((column == c).sum())))
    if fit_fatigue:
        fits.append(Fit(f"operator {op.id} fatigue_end", fe, fe_se, len(y)))
    new = dataclasses.replace(op, base_ct_s=base, fatigue_end=fe,
                              shift_modifiers=tuple(float(v) for v in new_mods[0]),
                              weekday_modifiers=tuple(float(v) for v in new_mods[1]))
    return new, fits


def calibrate(log: RealLog, cfg: TwinConfig, cond: Conditions, robot: RobotTimeModel,
              station_map: dict[str, str], base_scale: float, progress: bool = True) -> tuple[TwinConfig, list[Fit]]:
    """The config fitted to ``log``, and every fitted value with its standard error
    (see the module docstring). ``progress``: a bar of rows done on a terminal, for large logs."""
    model = cfg.human.fatigue_model
    if model not in FITTED_FATIGUE_MODELS:
        raise TwinError(f"calibrate fits eq. 4 with the {' or '.join(FITTED_FATIGUE_MODELS)} fatigue model; "
                        f"human.fatigue_model = {model!r} cannot be fitted; set it to one of those in the config")
    real = log.duration
    fits: list[Fit] = []
    robot_rows = log.rows_of(station_map["robot"])
    human_rows = log.rows_of(station_map["human"])
    if not robot_rows.any() and not human_rows.any():
        for twin_name in ("robot", "human"):
            if log.stoppages.get(station_map[twin_name]):
                raise log.no_cycles_error(station_map[twin_name], twin_name)
        raise TwinError(f"log {log.path} has no rows of the mapped stations; fix --station-map")
    new_robot = cfg.robot
    if robot_rows.any():
        f = _fit_robot(real[robot_rows], cond.speed_factor[robot_rows], robot, base_scale)
        fits.append(f)
        new_robot = dataclasses.replace(cfg.robot, time_scale=round(f.value, 6))
    human = np.flatnonzero(human_rows)
    # The fatigue fraction of every human cycle under the config's model (no variability: x does not depend on it).
    quiet = dataclasses.replace(cfg, human=dataclasses.replace(cfg.human, variability_cv=0.0))
    ticker = _Ticker(len(human), "calibrating", progress)
    try:
        x = np.empty(len(real))
        x[human] = replay_human(log, cond, quiet, human, np.random.default_rng(0), ticker)[1]
    finally:
        ticker.close()
    cv = cfg.human.variability_cv
    sigma = math.sqrt(math.log1p(cv * cv)) if cv > 0 else 0.0
    ops = []
    for op in cfg.operators:
        rows = np.flatnonzero(human_rows & (cond.operator == op.id))
        if len(rows) >= 3:
            new, op_fits = _fit_operator(op, real[rows], cond, rows, x[rows], sigma)
            ops.append(new)
            fits += op_fits
        else:
            ops.append(op)
    return dataclasses.replace(cfg, robot=new_robot, operators=tuple(ops)), fits
