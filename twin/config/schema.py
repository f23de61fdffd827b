"""The twin's configuration schema: typed, frozen dataclasses, one per TOML table.

Each field has a one-line doc with its unit and where its default comes from; its
``metadata`` holds the bounds that :mod:`twin.config.load` checks where a value enters
(``gt``, ``lt``, ``min``, ``max``, ``len``, ``choices``). ``twin/configs/default.toml``
holds the defaults (the paper's case study).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from twin.errors import TwinError

__all__ = [
    "WEEKDAYS", "DAYS", "SHIFTS", "Operator", "ShiftConfig", "LineConfig", "RobotConfig", "RecoveryFatigue", "HumanConfig", "HumanMotion",
    "FeedbackConfig", "RLConfig", "DQNConfig", "EnergyConfig", "ProcessConfig", "SafetyConfig", "CostConfig",
    "LogConfig", "SHIFT_BY", "ENERGY_BOOKING", "TwinConfig", "MAX_ACTIONS", "DEFAULT_CONFIG", "PAPER_CONFIG", "REALISTIC_CONFIG", "CONFIGS",
]

WEEKDAYS = ("mon", "tue", "wed", "thu", "fri")
"""The default working week (``line.working_days``); a weekday's number is its place in :data:`DAYS`."""
DAYS = ("mon", "tue", "wed", "thu", "fri", "sat", "sun")
"""The civil week, 0 = Monday .. 6 = Sunday."""
SHIFTS = ("am", "midday", "pm")
"""The default calendar's three shifts (no ``[[line.shifts]]``)."""
CONFIGS = Path(__file__).resolve().parents[1] / "configs"
"""The shipped configs, ``twin/configs/``."""
DEFAULT_CONFIG = CONFIGS / "default.toml"
PAPER_CONFIG = CONFIGS / "paper.toml"
"""The paper's case study: the default cell with a process window no speed fails."""
REALISTIC_CONFIG = CONFIGS / "realistic.toml"
"""A realistic day: breaks, a varying operator, upstream stoppages, SSM."""


def _positive(**extra: Any) -> dict:
    return {"gt": 0.0, **extra}


@dataclass(frozen=True)
class Operator:
    """One human operator's profile (paper eq. 4, Table 2)."""

    id: int = field(metadata={"min": 0, "max": 9})
    """Operator number, as the shift order names it (0-9: one digit of ``line.shift_order``)."""
    name: str = ""
    """A label, e.g. "experienced"."""
    base_ct_s: float = field(default=45.0, metadata=_positive(max=3600.0))
    """Base cycle time CT_n [s]."""
    fatigue_end: float = field(default=1.0, metadata=_positive(max=10.0))
    """Fatigue modifier at the end of a shift (1.0 = no fatigue)."""
    shift_modifiers: tuple[float, ...] | None = field(default=None, metadata={"gt": 0.0, "max": 10.0})
    """SM_n, one per shift of the day in the calendar's order (AM, midday, PM by default);
    left out: 1.0 for every shift (filled in on loading)."""
    weekday_modifiers: tuple[float, ...] = field(default=(1.0,) * 5, metadata={"gt": 0.0, "max": 10.0})
    """WM_n for Monday..Friday (5 entries) or Monday..Sunday (7: needed when the plant works
    Saturday or Sunday, ``line.working_days``)."""


@dataclass(frozen=True)
class ShiftConfig:
    """One shift of the plant's day (``[[line.shifts]]``), in the day's order."""

    name: str
    """Its name, as a log's shift column writes it (any case), e.g. "early"."""
    start_hour: float = field(metadata={"min": 0.0, "lt": 24.0})
    """Wall-clock hour it starts [h], e.g. 6.0 or 22.0 (a night shift may run past midnight)."""
    hours: float = field(metadata=_positive(max=24.0))
    """Its length [h], breaks included."""
    break_starts_h: tuple[float, ...] = field(default=(), metadata={"min": 0.0, "max": 24.0})
    """Scheduled breaks: hours into this shift at which the operator leaves; the robot works on.
    Sorted, each within the shift."""
    break_minutes: tuple[float, ...] = field(default=(), metadata={"gt": 0.0, "max": 480.0})
    """Length of each break [min], one per ``break_starts_h``."""


@dataclass(frozen=True)
class LineConfig:
    buffer_capacity: int = field(default=10, metadata={"min": 1})
    """Products the buffer holds (paper: 10); at most the MJCF's buffer slots (checked against the cell)."""
    target_per_hour: float = field(default=72.0, metadata=_positive(max=3600.0))
    """Demand [products/h]; TCT = time left in the shift / products still needed."""
    shift_hours: float = field(default=8.0, metadata=_positive(max=8.0))
    """Length of each of the default calendar's three shifts [h]; at most 8, so that a day's
    three fit in 24 h. A calendar of ``shifts`` gives each its own ``hours``."""
    start_weekday: str = field(default="mon", metadata={"choices": DAYS})
    """Weekday of the first simulated day; one of ``working_days``."""
    shift_order: str = field(default="123", metadata={"shift_order": True})
    """Operators of the day's shifts in the first week, one digit per shift in the day's order
    (AM, midday, PM by default; ``"12"`` for a calendar of two ``shifts``). It rotates weekly
    ("123" -> "231" -> "312") unless ``rotate_weekly`` is false."""
    rotate_weekly: bool = True
    """Whether the operators move one shift on every week (the paper's rotation)."""
    day_start_hour: float = field(default=6.0, metadata={"min": 0.0, "lt": 24.0})
    """Wall-clock hour at which the default calendar's AM shift starts; maps ISO timestamps of
    real logs to shifts. A calendar of ``shifts`` gives each its own ``start_hour``."""
    break_starts_h: tuple[float, ...] = field(default=(), metadata={"min": 0.0, "max": 8.0})
    """Scheduled breaks of the default calendar: hours into every shift at which the operator
    leaves (none by default); the robot works on. Sorted, each within the shift."""
    break_minutes: tuple[float, ...] = field(default=(), metadata={"gt": 0.0, "max": 480.0})
    """Length of each break [min], one per ``break_starts_h``."""
    shifts: tuple[ShiftConfig, ...] = ()
    """The plant's own calendar: its day's shifts in order (``[[line.shifts]]``), each with its
    start, length and breaks; their operators are ``shift_order``. Empty: the default
    calendar, three shifts (AM, midday, PM) of ``shift_hours`` back to back from
    ``day_start_hour``, each with the breaks ``break_starts_h``."""
    working_days: tuple[str, ...] = field(default=WEEKDAYS, metadata={"choices": DAYS})
    """The days the plant works, in week order (Monday to Friday by default); the others
    are a pause: the twin's line time runs through planned shifts only."""
    upstream_mtbf_min: float = field(default=0.0, metadata={"min": 0.0, "max": 1e6})
    """Mean time between upstream stoppages [min] (the infeed runs empty; exponential);
    0: the infeed never stops."""
    upstream_mttr_min: float = field(default=0.0, metadata={"min": 0.0, "max": 1e6})
    """Mean length of an upstream stoppage [min] (exponential)."""
    planned_cycle_s: float | None = field(default=None, metadata=_positive(max=3600.0))
    """The plant's planned run time per item (ISO 22400-2's PRI) of the robot cell [s], from
    its work plan; left out: the cell's mean good cycle at the fastest SF the plan allows
    (``robot.speed_max`` capped at the process window's edge; twin/line/kpi.py)."""

    def day_shifts(self) -> tuple[ShiftConfig, ...]:
        """The day's shifts in order: ``shifts``, or the default calendar's three."""
        if self.shifts:
            return self.shifts
        return tuple(ShiftConfig(name, (self.day_start_hour + k * self.shift_hours) % 24.0, self.shift_hours,
                                 self.break_starts_h, self.break_minutes) for k, name in enumerate(SHIFTS))


@dataclass(frozen=True)
class RobotConfig:
    """The robot as the line and its controllers see it.

    ``speed_min`` .. ``speed_max`` is the **controller's** range, what a controller
    or policy may choose; it must lie within the **cell's physical range**, the cell
    file's ``[motion] speed_factor_min`` .. ``speed_factor_max`` (0.5 .. 3.0 for the
    shipped cells), which the physics accepts and the calibrated table is swept over.
    The routine's defaults (``time_scale``, ``cure_s``) are the cell file's.
    """

    speed_min: float = field(default=0.5, metadata=_positive(max=100.0))
    """Slowest speed factor a controller may choose (the controller's range; at
    least the cell's ``MotionParams.cell_sf_min``)."""
    speed_max: float = field(default=1.5, metadata=_positive(max=100.0))
    """Fastest speed factor a controller may choose (the controller's range; at
    most the cell's ``MotionParams.cell_sf_max``)."""
    initial_speed: float = field(default=1.0, metadata=_positive(max=100.0))
    """Speed factor of the first cycle."""
    time_scale: float | None = field(default=None, metadata=_positive(max=100.0))
    """Nominal motion-time scale of the routine; default (and filled in on loading) the cell
    file's ``[motion] time_scale`` (the default cell's makes CT(1) = 50 s); `twin calibrate` fits it."""
    cure_s: float | None = field(default=None, metadata={"min": 0.0, "max": 3600.0})
    """Seconds of the cell's wait operation named ``cure``, not scaled by speed; default (and
    filled in on loading) the cell file's. None for a cell without a cure."""
    ct_variability: float = field(default=0.0, metadata={"min": 0.0, "max": 0.5})
    """Relative standard deviation of a per-cycle lognormal factor (mean 1) on the calibrated
    backend's robot cycle, its waits included: the cycle-to-cycle spread of a real robot
    beyond the swept table's; 0 = none (the table's own spread). `twin calibrate` fits it.
    Not a key of the swept tables; the physics backend's cycles are MuJoCo's own."""


@dataclass(frozen=True)
class RecoveryFatigue:
    fatigue_rate_per_h: float = field(default=0.25, metadata=_positive(max=100.0))
    """lambda [1/h] of Jaber & Neumann (2010): F rises as 1 - exp(-lambda t) at work."""
    recovery_rate_per_h: float = field(default=1.5, metadata={"min": 0.0, "max": 100.0})
    """mu [1/h]: F decays as exp(-mu t) while the operator is starved."""


@dataclass(frozen=True)
class HumanMotion:
    """Shares of a human cycle's eq. 4 time spent in each phase of the operator's
    motion (twin/human/motion.py); they must add up to 1. [A]: the project's
    assumption for a pick-assemble-place task at a bench."""

    reach_share: float = field(default=0.08, metadata={"gt": 0.0, "lt": 1.0})
    """Reach into the buffer for the oldest product."""
    take_share: float = field(default=0.08, metadata={"gt": 0.0, "lt": 1.0})
    """Take it to the station (it follows the hand)."""
    work_share: float = field(default=0.68, metadata={"gt": 0.0, "lt": 1.0})
    """Work on it with both hands."""
    put_share: float = field(default=0.08, metadata={"gt": 0.0, "lt": 1.0})
    """Put the finished product on the outfeed."""
    return_share: float = field(default=0.08, metadata={"gt": 0.0, "lt": 1.0})
    """Return the hand to rest."""

    @property
    def phase_ends(self) -> tuple[float, ...]:
        """Where each phase ends (reach, take, work, put, return), as a share of the cycle:
        the running sum of the shares (5 floats, the last 1 up to rounding)."""
        ends, total = [], 0.0
        for share in (self.reach_share, self.take_share, self.work_share, self.put_share, self.return_share):
            total += share
            ends.append(total)
        return tuple(ends)


@dataclass(frozen=True)
class HumanConfig:
    fatigue_model: str = field(default="linear", metadata={"choices": ("linear", "recovery")})
    """"linear" (the paper's ramp over the shift) or "recovery"."""
    variability_cv: float = field(default=0.0, metadata={"min": 0.0, "max": 2.0})
    """Coefficient of variation of a per-cycle lognormal factor; 0 = deterministic."""
    recovery: RecoveryFatigue = field(default_factory=RecoveryFatigue)
    motion: HumanMotion = field(default_factory=HumanMotion)


@dataclass(frozen=True)
class FeedbackConfig:
    buffer_target: float = field(default=3.0, metadata={"min": 0.0, "max": 1000.0})
    """Products the feedback controller keeps in the buffer."""
    buffer_gain: float = field(default=0.08, metadata={"min": 0.0, "max": 10.0})
    """Relative SF correction per product of buffer error."""
    ct_filter: float = field(default=0.3, metadata={"gt": 0.0, "max": 1.0})
    """Weight of the newest human cycle time in the running estimate."""
    break_lead_min: float = field(default=0.0, metadata={"min": 0.0, "max": 480.0})
    """Minutes before each scheduled break (``line.break_starts_h``) in which the
    buffer target is ``break_target`` instead: a feedback told the break schedule.
    0 (the default) = off, the purely reactive controller."""
    break_target: float = field(default=0.0, metadata={"min": 0.0, "max": 1000.0})
    """The buffer target [products] in the ``break_lead_min`` before a break."""


MAX_ACTIONS = 16
"""The most ``rl.buffer_targets`` (actions) a policy may have."""


@dataclass(frozen=True)
class RLConfig:
    """The MDP (paper §3, docs/paper.md)."""

    speed_step: float = field(default=0.05, metadata=_positive(max=2.5))
    """SF change of the increase / decrease actions."""
    reward: str = field(default="penalty", metadata={"choices": ("penalty", "weighted", "scaled", "cost")})
    """Reward structure: paper eq. 1 (penalty), eq. 2 (weighted) or eq. 3 (scaled), or
    ``cost``: the cycle's good products less its cost in EUR ([cost] prices) over
    ``rl.good_product_eur`` (twin/env/mdp.py)."""
    good_product_eur: float = field(default=0.04, metadata=_positive(max=1e6))
    """What a good product is worth to the ``cost`` reward [EUR]: one good product
    pays for this much idle, energy and scrap. Assumption [A]: about the tuned
    feedback controller's cost per good product on twin/configs/realistic.toml."""
    action: str = field(default="speed_step", metadata={"choices": ("speed_step", "buffer_target")})
    """What an action means: ``speed_step`` (the paper's): decrease / hold / increase SF
    by ``speed_step``; ``buffer_target``: action k sets the feedback controller's
    buffer target to ``buffer_targets[k]`` for this cycle, and the feedback (the
    config's [feedback] gain and filter) picks the SF (twin/env/mdp.py)."""
    buffer_targets: tuple[float, ...] = field(default=(0.0, 2.0, 4.0, 6.0, 8.0, 10.0),
                                              metadata={"min": 0.0, "max": 1000.0})
    """The buffer targets [products] of the ``buffer_target`` actions, one per action (2 to 16)."""
    observe_next_break: bool = False
    """Append ``next_break_s`` (seconds to the next scheduled break) to the paper's
    ten observations (:data:`twin.env.mdp.OBS_NAMES`); off, the paper's layout."""
    observe_operator_phase: bool = False
    """Append ``operator_phase`` (0 reach, 1 take, 2 work, 3 put, 4 return, 5 not working:
    starved or away) and ``operator_phase_left_s`` (seconds left in it, by the eq. 4 time)."""
    observe_upstream: bool = False
    """Append ``upstream_stopped`` (1 while an upstream stoppage holds the infeed empty, else 0)
    and ``upstream_state_s`` (seconds since the infeed last changed state; the stoppage's end
    is not shown)."""
    action_repeat: int = field(default=1, metadata={"min": 1, "max": 1000})
    """Robot cycles one decision holds its action for (the paper: 1). Above 1 an
    MDP step runs that many cycles and sums their rewards (frame skip, as DQN on
    Atari holds each action for 4 frames); a trained policy holds its action as
    long, so that it acts as it learnt."""
    reward_reference: str = ""
    """Training only: a controller spec (``feedback-tuned``, a tuned folder, ...) whose own run
    of each training day, on the same draws (common random numbers), is subtracted from the
    reward: each step less what the reference earned (the configured reward) over the same
    span of line time. Over a day that sums to the reference's day score, a constant no
    action changes, so the best policy is the same, with the day's shared shocks (stoppages,
    a slow operator) taken out. "" (default): off."""
    reward_base: float = field(default=10.0, metadata=_positive(max=1e6))
    """R of the rewards (paper: 10)."""
    w_target: float = field(default=1.0, metadata={"min": 0.0, "max": 1e6})
    """w1 of eq. 2, on |TCT - CT|."""
    w_collaborator: float = field(default=1.0, metadata={"min": 0.0, "max": 1e6})
    """w2 of eq. 2, on |CCT - CT|."""
    time_unit_s: float = field(default=50.0, metadata=_positive(max=1e6))
    """Every time in a reward is divided by this [s] (the nominal CT), so that the
    terms are of similar size."""
    w_errors: float = field(default=1.0, metadata={"min": 0.0, "max": 1e6})
    """Weight of the cycle's defects (eq. 3's errors term, also subtracted in eqs. 1 and 2)."""
    w_energy_per_kj: float = field(default=0.0, metadata={"min": 0.0, "max": 1e6})
    """Weight of the cycle's electrical energy per kJ in every reward; 0 = off."""
    episode_days: int = field(default=1, metadata={"min": 1, "max": 260})
    """Working days per episode (paper: one day)."""
    audit_every: int = field(default=0, metadata={"min": 0, "max": 1_000_000})
    """Episodes between physics audits of training on the calibrated backend
    (twin/experiments/audit.py; one shift of physics each); 0 = none."""
    audit_tolerance: float = field(default=0.05, metadata={"gt": 0.0, "max": 10.0})
    """A physics audit's drift beyond this (absolute) prints a warning."""


@dataclass(frozen=True)
class DQNConfig:
    """The learner; defaults are the paper's where it gives them."""

    hidden: tuple[int, ...] = field(default=(5,), metadata={"gt": 0, "max": 4096})
    """Hidden layer sizes (paper: one layer of 5; 10 and 2 x 10 compared)."""
    lr: float = field(default=0.0025, metadata=_positive(max=1.0))
    """Adam learning rate (paper: 0.0025)."""
    gamma: float = field(default=0.7, metadata={"min": 0.0, "max": 1.0})
    """Discount (paper: 0.7; 0.1 and 0.9 compared)."""
    epsilon_start: float = field(default=1.0, metadata={"min": 0.0, "max": 1.0})
    """Exploration rate of the first episode."""
    epsilon_min: float = field(default=0.01, metadata={"min": 0.0, "max": 1.0})
    """Floor of the exploration rate."""
    epsilon_decay: float = field(default=0.99, metadata={"gt": 0.0, "max": 1.0})
    """Per-episode factor of the exploration rate (paper: 0.99)."""
    episodes: int = field(default=500, metadata={"min": 1, "max": 1_000_000})
    """Training episodes (paper: 500)."""
    batch_size: int = field(default=32, metadata={"min": 1, "max": 1_000_000})
    """Minibatch per gradient step; one step after each transition (paper)."""
    replay_size: int = field(default=100_000, metadata={"min": 1, "max": 100_000_000})
    """Transitions kept in experience replay."""
    target_sync: int = field(default=500, metadata={"min": 1, "max": 100_000_000})
    """tau: gradient steps between copies of the online network to the target."""
    double_dqn: bool = False
    """Double DQN targets (option)."""
    huber: bool = False
    """Huber instead of squared TD loss (option)."""
    grad_clip: float = field(default=0.0, metadata={"min": 0.0, "max": 1e6})
    """Max gradient norm; 0 = no clipping (option)."""
    n_step: int = field(default=1, metadata={"min": 1, "max": 100})
    """Steps of the return each target sums before it bootstraps (n-step returns; 1 = the
    paper's one-step targets): r_t + gamma r_t+1 + ... + gamma^(n-1) r_t+n-1 + gamma^n max Q.
    The last n - 1 decisions of an episode start no transition (option)."""
    checkpoint_every: int = field(default=10, metadata={"min": 1, "max": 1_000_000})
    """Episodes between checkpoints."""


@dataclass(frozen=True)
class EnergyConfig:
    """The cell's electrical energy model (twin/robot/energy.py).

    Each joint's drive draws the mechanical power tau * qd of its actuator plus
    the Joule loss R (tau / (k_t N))^2 of its motor windings; braking power
    (negative) is recovered only in the share ``regen_fraction``. The drives'
    total is divided by ``drive_efficiency``; the controller's standby power
    runs all the time, the vacuum pump while suction is on, the dispenser while
    it lays the bead. The per-joint drives, base to flange, are the cell's robot's from the
    catalogue unless given here (:func:`twin.robot.energy.resolved_energy`). Sources per key
    in twin/configs/default.toml and assets/mjcf/<robot>/robot.toml.
    """

    gear_ratio: tuple[float, ...] = field(default=(), metadata={"gt": 0.0, "max": 1e4})
    """N per joint: the harmonic drives' reduction; empty: the catalogue's, for the cell's robot."""
    torque_constant_nm_per_a: tuple[float, ...] = field(default=(), metadata={"gt": 0.0, "max": 100.0})
    """k_t per joint, on the motor side [N m/A]; empty: the catalogue's."""
    winding_resistance_ohm: tuple[float, ...] = field(default=(), metadata={"min": 0.0, "max": 1000.0})
    """R per joint: phase-to-phase winding resistance of each motor [ohm]; empty: the catalogue's."""
    regen_fraction: float = field(default=0.0, metadata={"min": 0.0, "max": 1.0})
    """Share of braking (negative) drive power fed back; 0 = burnt in the braking resistor."""
    drive_efficiency: float = field(default=0.9, metadata={"min": 0.05, "max": 1.0})
    """Efficiency of the drive electronics between the mains and the motors; `twin calibrate` fits it."""
    standby_w: float | None = field(default=None, metadata={"min": 0.0, "max": 10_000.0})
    """The always-on power [W]: controller, teach pendant and each joint's electronics with its brake
    released; left out (None), the catalogue's for the cell's robot
    (:func:`twin.robot.energy.always_on_w`, 92 W for the UR5e); `twin calibrate` fits it."""
    vacuum_w: float = field(default=20.0, metadata={"min": 0.0, "max": 10_000.0})
    """The vacuum pump while suction is on [W]."""
    dispenser_w: float = field(default=15.0, metadata={"min": 0.0, "max": 10_000.0})
    """The glue dispenser while it lays the bead [W]."""


@dataclass(frozen=True)
class ProcessConfig:
    """The process window of the cell: what makes a glue bead or a join good
    (twin/robot/quality.py). Sources per key in twin/configs/default.toml."""

    bead_width_mm: float = field(default=2.0, metadata=_positive(max=100.0))
    """Nominal bead width [mm]; its cross-section is a half disc, pi w^2 / 8."""
    dispenser_max_flow_mm3_s: float = field(default=125.0, metadata=_positive(max=1e9))
    """Largest volume flow of the dispenser's pump [mm^3/s]; faster than
    flow / cross-section the bead thins."""
    bead_width_tolerance: float = field(default=0.1, metadata={"gt": 0.0, "lt": 1.0})
    """A bead point is in tolerance while its width is at least (1 - this) of nominal."""
    bead_offset_tolerance_mm: float = field(default=1.4, metadata=_positive(max=1000.0))
    """...and the nozzle is within this of the bead path, laterally [mm]."""
    bead_good_fraction: float = field(default=0.95, metadata={"gt": 0.0, "max": 1.0})
    """A bead is good when at least this share of its length is in both tolerances."""
    join_force_limit_n: float = field(default=25.0, metadata=_positive(max=1e9))
    """Peak cap-housing contact force of the press above which the housing cracks [N]."""


@dataclass(frozen=True)
class SafetyConfig:
    """Safety-rated speed of the arm near the operator (twin/robot/safety.py).

    ``mode``: ``ssm`` (speed and separation monitoring, ISO 10218-2:2025, which took over
    ISO/TS 15066:2016's clauses on it; :mod:`twin.robot.ssm`), ``reduced_zone``
    (UR-style reduced mode while a hand is in the shared zone) or ``off``. The other keys
    are the model's parameters; [A] marks an assumption (docs/safety.md lists each with its source).
    """

    mode: str = field(default="ssm", metadata={"choices": ("ssm", "reduced_zone", "off")})
    """Which safety function slows the arm; ``ssm`` by default, for this is a collaborative
    cell. With a mode on, the calibrated backend needs a slowdown sweep (about an hour on
    two cores) for every new cell, motion, process or safety key (docs/safety.md)."""
    human_speed_m_s: float = field(default=1.6, metadata=_positive(max=10.0))
    """K, the person's approach speed where the separation needed exceeds ``hand_speed_until_m``
    [m/s]: ISO 13855, 1.6 m/s (the separation then at least ``hand_speed_until_m``)."""
    hand_speed_m_s: float = field(default=2.0, metadata=_positive(max=10.0))
    """K where the separation needed is at most ``hand_speed_until_m`` [m/s]: ISO 13855, 2.0 m/s."""
    hand_speed_until_m: float = field(default=0.5, metadata={"min": 0.0, "max": 10.0})
    """Where ISO 13855's approach speed changes from ``hand_speed_m_s`` to ``human_speed_m_s`` [m]: 0.5 m."""
    sensor_response_s: float = field(default=0.055, metadata={"min": 0.0, "max": 10.0})
    """The safety sensor's response time [s]: a 3D time-of-flight safety camera, SICK safeVisionary2,
    "response time from approximately 55 ms" (at its fastest multiple-sampling setting; SICK's
    operating instructions 8025919 give the time per setting). Part of T_r."""
    reaction_time_s: float | None = field(default=None, metadata={"min": 0.0, "max": 10.0})
    """T_r [s]: unset, the sensor's response plus the arm's safety reaction before braking
    (``sensor_response_s`` + the catalogue's ``[stopping] reaction_s``: 55 + 24 ms); a number overrides both."""
    stop_deceleration_m_s2: float | None = field(default=None, metadata=_positive(max=1000.0))
    """Unset, the arm brakes each joint at the rate of its maker's published stopping data (the
    catalogue's ``[stopping]``: T_s from the joints' speeds, S_s = v_r T_s / 2). A number is a
    constant deceleration of the tool instead [m/s^2] (T_s = v_r / a_s, S_s = v_r^2 / (2 a_s)) [A]."""
    intrusion_m: float = field(default=0.128, metadata={"min": 0.0, "max": 10.0})
    """C [m]: ISO 13855's intrusion distance for a sensor of detection capability d <= 40 mm,
    C = 8 (d - 14 mm); 0.128 m for a camera configured to detect a hand, d = 30 mm [A: the setting]."""
    human_uncertainty_m: float = field(default=0.05, metadata={"min": 0.0, "max": 10.0})
    """Z_d: the person's position uncertainty, the sensor's tolerance zone [A: safeVisionary2's not read]."""
    robot_uncertainty_m: float = field(default=0.02, metadata={"min": 0.0, "max": 10.0})
    """Z_r: the robot's position uncertainty: UR's safety system's TCP position trueness, 20 mm
    (UR5/CB3 user manual, "Limiting safety-related functions")."""
    reduced_speed_m_s: float = field(default=0.25, metadata=_positive(max=10.0))
    """The tool's speed limit in reduced mode, ISO 10218-1 (5.6): 250 mm/s."""
    check_period_s: float = field(default=0.05, metadata={"min": 0.01, "max": 1.0})
    """How often the separation is measured and the speed decided [s]; SSM predicts across it
    (:mod:`twin.robot.ssm`). At least one
    control step (10 ms: checks happen between control steps, a shorter period would check as
    often and only key a new slowdown sweep), rounded to whole control steps."""
    operator_clearance_m: float = field(default=0.1, metadata={"gt": 0.0, "max": 1.0})
    """The operator gives way to the arm: a reach that comes this close to it [m] is
    withdrawn to rest, and begun again once the arm's tool has left the shared zone [A]."""


@dataclass(frozen=True)
class CostConfig:
    """What the robot cell's good products cost (twin/line/kpi.py, ``cost_breakdown``): per good
    product, labour (``operator_eur_per_h`` x planned hours) + depreciation
    (``robot_depreciation_eur_per_h`` x planned hours) + energy (kWh x ``energy_eur_per_kwh``)
    + material (good x ``material_eur_per_good``) + scrap (scrapped x ``scrap_eur_per_part``),
    all over the good products; the margin with a ``price_eur_per_good``. The idle rates
    are the learner's ``cost`` reward's prices of a cycle's idle (twin/env/mdp.py), not part
    of the cost per good product, which pays every planned hour whether busy or idle. Every
    default is an assumption [A] (sources in twin/configs/default.toml)."""

    energy_eur_per_kwh: float = field(default=0.20, metadata={"min": 0.0, "max": 100.0})
    """Electricity [EUR/kWh]."""
    operator_eur_per_h: float = field(default=35.0, metadata={"min": 0.0, "max": 1e5})
    """The operator's loaded labour cost per paid hour [EUR/h], charged for every planned hour."""
    robot_depreciation_eur_per_h: float = field(default=3.4, metadata={"min": 0.0, "max": 1e5})
    """The robot cell's depreciation per planned hour [EUR/h]."""
    material_eur_per_good: float = field(default=2.0, metadata={"min": 0.0, "max": 1e6})
    """Material of one good product (housing, cap, glue) [EUR]."""
    scrap_eur_per_part: float = field(default=2.0, metadata={"min": 0.0, "max": 1e6})
    """Material of one scrapped product (housing, cap, glue) [EUR]."""
    price_eur_per_good: float = field(default=0.0, metadata={"min": 0.0, "max": 1e6})
    """What a good product sells for [EUR], for the margin per good product; 0 = not given
    (no margin is reported)."""
    robot_idle_eur_per_h: float = field(default=15.0, metadata={"min": 0.0, "max": 1e5})
    """The ``cost`` reward's price of an hour of robot idle (depreciation, floor space,
    maintenance) [EUR/h]; not in the cost per good product."""
    operator_idle_eur_per_h: float = field(default=35.0, metadata={"min": 0.0, "max": 1e5})
    """The ``cost`` reward's price of an hour of operator idle (loaded labour) [EUR/h]; not
    in the cost per good product."""


@dataclass(frozen=True)
class LogConfig:
    """How a plant's log reads (``twin validate`` and ``twin calibrate --log``), written
    once in the config so that the command line need not repeat it; each key has a flag of
    the same name that overrides it (docs/validation.md, "Logs from where plants keep them")."""

    columns: dict[str, str] = field(default_factory=dict)
    """The plant's column for each of the twin's column names, e.g. ``{station = "Station",
    start = "StartTime"}`` (headers match case-insensitively)."""
    ignore: tuple[str, ...] = ()
    """The plant's columns that are not read (an ``id`` key, a comment)."""
    separator: str = ""
    """A CSV's field separator, one character (``\\t`` a tab); "" = sniffed from the file."""
    decimal: str = ""
    """A CSV's decimal mark, ``.`` or ``,``; "" = sniffed (a comma only where the separator is not one)."""
    encoding: str = ""
    """A CSV's text encoding (e.g. ``cp1252``); "" = UTF-8, or what a byte order mark says."""
    time_format: str = ""
    """A ``strptime`` format for the timestamps (e.g. ``%d/%m/%Y %H:%M:%S``); "" = the
    common formats (ISO 8601, ``02.03.2026 06:00:53``, ``2026/03/02 06:00:53``) or seconds."""
    timezone: str = ""
    """The plant's IANA time zone (e.g. ``Europe/Berlin``): timestamps with a zone are put
    on its wall clock, plain ones read as its local time; "" = as written."""
    shift_by: str = field(default="either", metadata={"choices": ("either", "start", "end", "majority")})
    """Which time of a cycle its shift label names: its start, its end, the shift that holds
    most of it, or ``either`` end."""
    operators: dict[str, int] = field(default_factory=dict, metadata={"min": 0, "max": 9})
    """The plant's operator ids for the config's operators, e.g. ``{"OP-1117" = 1}``."""
    sheet: str = ""
    """An Excel workbook's sheet; "" = its first."""
    energy_booking: str = field(default="since_previous", metadata={"choices": ("since_previous", "cycle")})
    """What a robot row's energy reading covers: ``since_previous``, from the robot's previous
    cycle's end to this one's (a meter's counter read at every cycle's end, as the twin's own
    trace books it: the idle before a cycle, a stoppage, is in its reading), or ``cycle``, the
    cycle's own start to end."""


SHIFT_BY = ("either", "start", "end", "majority")
"""The rules ``log.shift_by`` (``--shift-by``) names."""
ENERGY_BOOKING = ("since_previous", "cycle")
"""What a log's energy reading covers (``log.energy_booking``, ``--energy-booking``)."""


@dataclass(frozen=True)
class TwinConfig:
    cell: str = "glue-join"
    """The robot cell (:mod:`twin.cell.spec`): a shipped cell's name, or a cell folder; a path
    in a config file is relative to that file (and stored resolved)."""
    line: LineConfig = field(default_factory=LineConfig)
    robot: RobotConfig = field(default_factory=RobotConfig)
    human: HumanConfig = field(default_factory=HumanConfig)
    feedback: FeedbackConfig = field(default_factory=FeedbackConfig)
    rl: RLConfig = field(default_factory=RLConfig)
    dqn: DQNConfig = field(default_factory=DQNConfig)
    energy: EnergyConfig = field(default_factory=EnergyConfig)
    process: ProcessConfig = field(default_factory=ProcessConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    cost: CostConfig = field(default_factory=CostConfig)
    log: LogConfig = field(default_factory=LogConfig)
    operators: tuple[Operator, ...] = ()

    def operator(self, operator_id: int) -> Operator:
        for op in self.operators:
            if op.id == operator_id:
                return op
        raise TwinError(f"no operator {operator_id} in the config; add an [[operators]] entry with id = {operator_id}")
