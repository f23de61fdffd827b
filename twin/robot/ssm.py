"""Speed and separation monitoring: the protective separation distance and the speed it allows.

ISO 10218-2:2025 (which took over ISO/TS 15066:2016's clauses on SSM) gives the protective
separation distance for a robot moving at ``v_r`` towards a person as

    S_p = S_h + S_r + S_s + C + Z_d + Z_r,   S_h = K (T_r + T_s),   S_r = v_r T_r,

with K the person's approach speed, T_r the reaction time (the sensor's response and the
robot's safety system's, before braking begins), T_s and S_s the robot's stopping time and
distance, C the intrusion distance and Z_d, Z_r the position uncertainties of person and robot.

**K by ISO 13855.** 2.0 m/s where the distance so found is at most 0.5 m; otherwise 1.6 m/s,
the distance then at least 0.5 m (:meth:`SSM.separation`). S_p stays continuous and grows with
``v_r``.

**Stopping from the arm's published data.** Each joint brakes at the rate of its maker's
stopping table (the catalogue's ``[stopping]``): joint ``j`` at ``|qd_j|`` stops in
``|qd_j| / alpha_j``, so T_s = max_j |qd_j| / alpha_j, and the tool, its speed falling to 0
over T_s, travels S_s = v_r T_s / 2. Followed at a speed scale ``s`` (the monitor slows the arm
along its path), the joints' speeds, ``v_r`` and T_s all scale with ``s``; S_p is then a
quadratic in ``s`` and the fastest scale a separation allows is its root (:meth:`SSM.allowed_scale`).

**Prediction across the check.** The monitor measures the separation every check period
(``[safety] check_period_s``) and holds its decision until the next check. So that S_p holds
at every step in between, and not only at the checks, it decides as though its reaction time
were T_r plus the horizon to the next check (:attr:`SSM.horizon_s`): the person may close in
at K and the arm at its speed through that horizon too, and the arm's speed is taken at its
highest over the horizon. Where it must slow, it picks the scale it can brake to and still find
S_p at the scale it brakes to (:meth:`SSM.allowed_scale`), the separation shrinking while it
brakes by at most the braking distances of person and arm. While it brakes, S_p at the
current speed may exceed the separation by the reaction terms (K + v_r) T_r, which braking
has already spent; the separation never falls below the stopping part, K T_s + S_s + C + Z:
the one exception the standard allows (a robot in a protective stop, within its stopping
distance). tests/test_ssm.py checks both at every physics step of a day on every shipped cell.
"""

from __future__ import annotations

import math

import numpy as np

from twin.config import SafetyConfig
from twin.errors import TwinError

__all__ = ["SSM"]


class SSM:
    """The SSM model of one arm in one cell (module docstring).

    Args:
        cfg: the config's ``[safety]``.
        deceleration_rad_s2: per arm joint, base first, the braking rate of the arm's published
            stopping data [rad/s^2] (:attr:`twin.cell.catalogue.Stopping.deceleration_rad_s2`);
            unused where ``cfg.stop_deceleration_m_s2`` is given.
        safety_reaction_s: the arm's safety system's reaction before braking [s]
            (the catalogue's ``[stopping] reaction_s``); unused where ``cfg.reaction_time_s`` is given.
        horizon_s: how far ahead the monitor must see [s]: its check period plus a control step.
    """

    def __init__(self, cfg: SafetyConfig, deceleration_rad_s2: "tuple[float, ...]" = (),
                 safety_reaction_s: float = 0.0, horizon_s: float = 0.0) -> None:
        self.cfg = cfg
        if cfg.stop_deceleration_m_s2 is None and not deceleration_rad_s2:
            raise TwinError("the arm's catalogue entry has no [stopping] data; give [safety] "
                            "stop_deceleration_m_s2 (the tool's deceleration in a protective stop, m/s^2)")
        self.alpha = np.asarray(deceleration_rad_s2, dtype=float)
        self.t_r = float(cfg.reaction_time_s) if cfg.reaction_time_s is not None \
            else float(cfg.sensor_response_s + safety_reaction_s)
        """T_r [s]: the sensor's response plus the arm's safety reaction, or the config's."""
        self.horizon_s = float(horizon_s)
        self.t_decide = self.t_r + self.horizon_s
        """The reaction time the monitor decides with [s]: T_r plus its horizon."""
        self.cz = float(cfg.intrusion_m + cfg.human_uncertainty_m + cfg.robot_uncertainty_m)
        """C + Z_d + Z_r [m]."""

    # -- the standard's formula ----------------------------------------------------------------
    def stop_time(self, v_r: float, qd: "np.ndarray | None" = None) -> float:
        """T_s [s] of the arm at tool speed ``v_r`` [m/s] and joint speeds ``qd`` (n,) [rad/s]:
        the slowest joint's ``|qd_j| / alpha_j``, or ``v_r / a_s`` with a configured tool deceleration."""
        if self.cfg.stop_deceleration_m_s2 is not None or qd is None:
            a = self.cfg.stop_deceleration_m_s2
            return v_r / a if a is not None else 0.0
        return float((np.abs(qd) / self.alpha).max())

    def separation(self, v_r: float, t_s: float, t_r: float | None = None) -> float:
        """S_p [m] for the tool at ``v_r`` [m/s] stopping in ``t_s`` [s] (S_s = v_r t_s / 2), the
        reaction time being ``t_r`` [s] (T_r if None); K by ISO 13855 (module docstring)."""
        t_r = self.t_r if t_r is None else t_r
        robot = v_r * t_r + 0.5 * v_r * t_s + self.cz
        near = self.cfg.hand_speed_m_s * (t_r + t_s) + robot
        if near <= self.cfg.hand_speed_until_m:
            return near
        return max(self.cfg.human_speed_m_s * (t_r + t_s) + robot, self.cfg.hand_speed_until_m)

    def rest(self) -> float:
        """S_p of an arm at rest [m]: K T_r + C + Z_d + Z_r."""
        return self.separation(0.0, 0.0)

    # -- the monitor's decision ----------------------------------------------------------------
    def needed(self, v: float, t_s: float) -> float:
        """The separation [m] at or beyond which the arm may run at full scale until the next
        check: S_p with the monitor's reaction time (:attr:`t_decide`), ``v`` [m/s] and ``t_s``
        [s] being the path's highest tool speed and stop time over the horizon."""
        return self.separation(v, t_s, self.t_decide)

    def _root(self, d: float, k: float, v: float, t_s: float) -> float:
        """The largest scale s with S_p(s) <= ``d`` for approach speed ``k``, the path's tool
        speed ``v`` and stop time ``t_s`` at s = 1: the root of
        (v t_s / 2) s^2 + (k t_s + v T) s + (k T + C + Z - d) = 0, T = :attr:`t_decide`."""
        t = self.t_decide
        c = k * t + self.cz - d
        if c >= 0.0:
            return 0.0
        a, b = 0.5 * v * t_s, k * t_s + v * t
        if a <= 1e-12:
            return math.inf if b <= 1e-12 else -c / b
        return (-b + math.sqrt(b * b - 4.0 * a * c)) / (2.0 * a)

    def allowed_scale(self, d: float, v: float, t_s: float, s: float) -> float:
        """The speed scale in [0, 1] the monitor asks for at separation ``d`` [m], the path's
        tool speed being ``v`` [m/s] and its stop time ``t_s`` [s] at full scale (their highest
        over the horizon) and the arm's scale now ``s``.

        At or below the fastest scale S_p allows (with the monitor's reaction time), that scale.
        Where that is below ``s`` the arm brakes, and while it brakes the separation may shrink
        by the braking distances of person and arm; it brakes to the scale ``s_t`` whose S_p
        still holds when braking ends: d - K (T + s t_s) - v t_s s^2 / 2 - C - Z >= s_t v T."""
        cfg = self.cfg
        k = cfg.hand_speed_m_s if d <= cfg.hand_speed_until_m else cfg.human_speed_m_s
        best = min(1.0, self._root(d, k, v, t_s))
        if best >= s or v * self.t_decide <= 1e-12:
            return max(0.0, best)
        k = cfg.hand_speed_m_s
        t = self.t_decide
        room = d - k * (t + s * t_s) - 0.5 * v * t_s * s * s - self.cz
        return min(best, max(0.0, room / (v * t)))
