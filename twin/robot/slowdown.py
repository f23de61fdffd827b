"""The safety slowdown swept from the physics: the calibrated backend's surrogate of it.

With ``safety.mode`` on, the arm loses time when the operator's reach (and the
take that follows it) overlaps a robot motion near the buffer. The table holds
the seconds lost (with the protective stops, the smallest separation and the
seconds the operator lost giving way to the arm), measured in MuJoCo, as a
function of

* the speed factor SF (the controllers' grid, 0.5 .. 1.5 by 0.25, and 0.9, 1.1, 1.2);
* the operator's cycle time ct (its phases scale with it: 40, 50, 60 s);
* the offset of the take from the start of the robot phase, ``delta`` [s],
  from before the phase (a reach still under way; for the place, from a
  minute before it, the operator then at work, putting down or going back)
  to its end (by 0.25 s for the pre-place work from 8 s before it to 24 s
  into it and for the place from 3 s before it to 12 s into it, by 1 s for the
  rest of the place, by 2 s for the rest of the pre-place work);

for the two phases of a robot cycle apart: the work before the place
(pick, join, glue; the cure is a wait and costs nothing) and the place. Each
row is one physics half-cycle with one operator cycle scheduled at that
offset. An offset far from the phase gives the loss with the operator at its
station (the baseline).

Which slots: on the line the arm fills the lowest free slot and the operator
takes the oldest product, so with the few products a paced buffer holds the
two meet over the first slots of the front row. Whether and how long the arm
slows depends on both slots, not only on which side of the arm the hand is,
so the place is swept for each of the :data:`PAIRS` the line meets, and the
line looks up the pair of each take. A blocked robot places into the very slot a take empties, once the
operator's hand has its product out, at the end of the reach
(:meth:`twin.line.Line._slot_to_fill`), so for offsets up to minus the
reach's length the operator reaches into the arm's own slot (those rows
depend on the arm's slot alone and are swept once per slot). During the
pre-place work the operator reaches into one of :data:`PRE_SLOTS` (the front
row's first four; a take from another slot is looked up as the swept slot of its
column, or the nearest column). Every place row
starts from a copy of one cell waiting to place, so the work before the
place is stepped once per (SF, ct), not once per row.

The line applies it from the two timelines it already has
(:class:`twin.robot.backends.CalibratedBackend`): for each take near a phase,
the loss at its offset, summed over takes for the pre-place work and the
largest one for the place (its baseline otherwise), interpolated in SF,
offset and ct (the separation: the nearest offset's, the smallest of the SF and ct corners),
each (SF, ct) corner read where its arm and operator meet as they do at the looked-up point
(the pre-place work: the hand in its slot; the place: the operator's change of motion nearest
the place's middle; :meth:`SlowdownTable.pre_effect`, :meth:`SlowdownTable.place_effect`).
The place looks back a minute, so the last take's row puts the operator at work, putting
down or going back; a place with no take in that minute gets the row of its own slot with
the operator at work if a cycle still runs, else at rest (:meth:`SlowdownTable.place_baseline`).
A place that looked back only 12 s, every other place given the row of an operator at rest
beside slot 0, lost 0.12 s at SF 1.2 against the physics' 0.49 s.

Stored as ``safety_slowdown-<key>.npz`` beside the cycle table (committed for
the shipped configs, else swept into the user's cache), with what it holds: the table version,
its axes and each column's unit (:meth:`SlowdownTable.schema`; read as the cycle table is,
:func:`twin.robot.table.read_table`).
"""

from __future__ import annotations

import bisect
import dataclasses
import functools
import hashlib
import math
from pathlib import Path

import numpy as np

from twin.cell.spec import CellSpec
from twin.config import HumanMotion, TwinConfig, config_cell, motion_params
from twin.errors import TwinError

__all__ = ["SlowdownTable", "COLUMNS", "UNITS", "NO_EFFECT", "SPEEDS", "CYCLE_TIMES", "PAIRS", "PRE_SLOTS",
           "PRE_OFFSETS", "PLACE_OFFSETS", "METHODS", "pairs_for", "pre_slots_for"]

SPEEDS = (0.5, 0.75, 0.9, 1.0, 1.1, 1.2, 1.25, 1.5)
"""Speed factors of the sweep: the controllers' grid (0.5 .. 1.5 by 0.25) and 0.9, 1.1, 1.2,
where the feedback controllers run (1.2 is the default cell's process-window edge, where a
feedback day spends half its cycles). The loss is not linear in SF between 1.0 and 1.25: at
SF 1.2 beside a 45 s operator, the pre-place work lost 0.72-0.75 s in the physics, 0.70-0.72 s
read between 1.0 and 1.25; and a paced line's cycles sit at about 1 s lost there, where 0.01 s
of bias moves 7% of them across :data:`twin.line.sim.SLOWED_S`."""
CYCLE_TIMES = (40.0, 50.0, 60.0)
"""Operator cycle times of the sweep [s]."""
PAIRS = ((0, 1), (2, 0), (1, 0), (1, 2), (3, 2), (0, 3), (2, 1), (1, 3), (3, 0), (2, 3), (3, 1), (0, 2))
"""The place's sweeps: (the slot the arm places into, the slot a take is from), the pairs of
the buffer's front row that a paced line meets, most often first (they held 94% of the takes
near a place, same-slot takes aside, over 60 calibrated days of static and feedback control).
Other pairs are looked up as the nearest of these (:meth:`SlowdownTable.pair_of`). A cell whose
rows are narrower sweeps those of its front row (:func:`pairs_for`)."""
PRE_SLOTS = (0, 1, 2, 3)
"""The slots the operator's take is swept from during the pre-place work (each its own rows).
The reach into a slot meets the arm's pick, join and glue moves differently: over an hour of
feedback physics (SF 1.2, 44 s operator cycles), takes from slot 2 cost the work before the
place 0.64 s on average and those from slot 0 0.50 s; fresh runs with each take's own slot
summed to 108.9 s against the line's 110.0 s, with slot 0 for every take to 94.7 s (a
table swept for slot 0 alone: 92.4 s). A narrower row sweeps its own (:func:`pre_slots_for`)."""


def pairs_for(columns: int) -> tuple[tuple[int, int], ...]:
    """The :data:`PAIRS` a cell with ``columns`` slots a row sweeps: those of its front row
    (all twelve from four columns on)."""
    found = tuple(p for p in PAIRS if max(p) < columns)
    return found or ((0, 0),)


def pre_slots_for(columns: int) -> tuple[int, ...]:
    """The :data:`PRE_SLOTS` a cell with ``columns`` slots a row sweeps."""
    return tuple(k for k in PRE_SLOTS if k < columns)
PRE_OFFSETS = tuple(float(x) for x in np.concatenate([np.arange(-12.0, -8.0, 2.0), np.arange(-8.0, 24.0, 0.25),
                                                        np.arange(24.0, 46.0, 2.0)]))
"""Take offsets from the start of the pre-place work [s]: 0.25 s apart from 8 s before it to
24 s into it, 2 s elsewhere. The loss swings with the offset as the reach meets one or
another of the arm's moves: at SF 1.2 beside a 45 s operator, between 0.2 and 0.8 s with a
period of about 3.5 s over the first 17 s, which a 2 s grid smoothed to about 0.5 s
throughout (so the calibrated pre-place losses spread less than the physics'), and a 0.5 s
grid cut its crests by up to 0.03 s (a line paced at SF 1.2 sits on one:
0.72-0.75 s lost in the physics, 0.70-0.72 s in that table)."""
PLACE_OFFSETS = tuple(float(x) for x in np.concatenate([np.arange(-60.0, -12.0, 1.0), np.arange(-12.0, -3.0, 1.0),
                                                          np.arange(-3.0, 12.0, 0.25), np.arange(12.0, 27.0, 1.0)]))
"""Take offsets from the start of the place [s]: 0.25 s apart where the loss and the
operator's wait change fast (whether the operator gives way flips within a second),
1 s elsewhere, from a minute before the place (the operator then works at its station,
puts the product down or goes back, through the longest swept cycle)."""
AT_WORK_OFFSET = -20.0
"""A take this long before the place [s] (in :data:`PLACE_OFFSETS`): its operator is at
work during the place, 20 s into a cycle whose work runs from 16% to 84% of 40-60 s."""
_FORMAT = 7
_REPLAY_FORMAT = 1
METHODS = ("physics", "replay")
"""How the slowdown is swept: every row in the full physics, or the arm's paths replayed
kinematically beside the operator (:mod:`twin.robot.replay`)."""
METHOD_WORDS = {"physics": "the full physics", "replay": "kinematic replay of the arm's paths"}
COLUMNS = ("lost_s", "stops", "min_separation_m", "operator_wait_s")
"""Per row: seconds the arm lost, protective stops, smallest separation [m] (inf where never
measured) and seconds the operator lost giving way to the arm."""
UNITS = {
    "lost_s": ("s", "seconds the arm lost to the safety function"),
    "stops": ("1", "protective stops"),
    "min_separation_m": ("m", "smallest separation (inf where never measured)"),
    "operator_wait_s": ("s", "seconds the operator lost giving way to the arm"),
}
"""Each of :data:`COLUMNS` (the last axis of a table's ``pre`` and ``place``) -> (unit,
meaning); unit ``1`` is a count."""
NO_EFFECT = (0.0, 0.0, math.inf, 0.0)
"""The :data:`COLUMNS` of a take too far from a phase to touch it."""


def _sweep_one(args: tuple) -> tuple[int, int, list, list]:
    from twin.config import config_from_dict
    from twin.robot.physics import PhysicsCell

    spec, mjcf, cfg_dict, i_sf, i_ct, method = args
    cfg = config_from_dict(cfg_dict)
    params = motion_params(cfg, spec)
    columns = spec.buffer.columns
    sf, ct = SPEEDS[i_sf], CYCLE_TIMES[i_ct]
    settle = None
    if method == "replay":
        from twin.robot.replay import ReplayCell, settle_times

        alone = PhysicsCell(mjcf, params, energy=cfg.energy, process=cfg.process, cell=spec)
        settle = settle_times(alone, sf, tuple(sorted({arm for arm, _ in pairs_for(columns)})))
    if settle is not None:
        cell = ReplayCell(mjcf, params, energy=cfg.energy, process=cfg.process, safety=cfg.safety,
                          human_motion=cfg.human.motion, cell=spec, settle_s=settle)
    else:  # the physics, or an SF whose robot-alone cycle is scrapped: nothing to replay, its rows in the physics
        cell = PhysicsCell(mjcf, params, energy=cfg.energy, process=cfg.process, safety=cfg.safety,
                           human_motion=cfg.human.motion, cell=spec)
    index = cell.pool.size - 1
    reach_s = cfg.human.motion.reach_share * ct

    def measured(cell, ops) -> tuple[float, float, float, float]:
        seps = [op.min_separation_m for op in ops if op.min_separation_m is not None]
        return (float(sum(op.safety_slowdown_s for op in ops)), float(sum(op.protective_stops for op in ops)),
                min(seps) if seps else np.inf, _waited(cell))

    pre = []
    for hand in pre_slots_for(columns):
        rows = []
        for delta in PRE_OFFSETS:
            cell.reset()
            cell.schedule_human(delta, ct, hand, index)
            report = cell.begin_cycle(sf, np.random.default_rng(0))
            rows.append(measured(cell, report.operations if report is not None else cell.pending_operations))
        pre.append(rows)
    # Every place row starts from the same cell, waiting to place: copied, not re-run (the
    # same rows to the bit; the model is shared, the data copied whole).
    cell.reset()
    if cell.begin_cycle(sf, np.random.default_rng(0)) is not None:  # scrapped before the place: nothing to slow
        return i_sf, i_ct, pre, [[NO_EFFECT] * len(PLACE_OFFSETS) for _ in pairs_for(columns)]

    def place_row(arm: int, hand: int, delta: float) -> tuple[float, float, float, float]:
        row = cell.fork()
        row.schedule_human(row.time_s + delta, ct, hand, index)
        return measured(row, row.finish_cycle(arm).operations[-1:])

    own_slot: dict[tuple[int, float], tuple] = {}  # a reach done before the place: into the arm's own slot
    place = []
    for arm, hand in pairs_for(columns):
        rows = []
        for delta in PLACE_OFFSETS:
            if delta <= -reach_s:
                if (arm, delta) not in own_slot:
                    own_slot[arm, delta] = place_row(arm, arm, delta)
                rows.append(own_slot[arm, delta])
            else:
                rows.append(place_row(arm, hand, delta))
        place.append(rows)
    return i_sf, i_ct, pre, place


@functools.lru_cache(maxsize=None)
def _pair_index(pairs: tuple, arm: int, hand: int) -> int:
    step = hand - arm
    return min(range(len(pairs)), key=lambda k: (abs((pairs[k][1] - pairs[k][0]) - step),
                                                 abs(pairs[k][0] - arm), -(pairs[k][1] - pairs[k][0])))


@functools.lru_cache(maxsize=None)
def _pre_index(slots: tuple, column: int) -> int:
    return min(range(len(slots)), key=lambda k: (abs(slots[k] - column), slots[k]))


def _axis(offsets) -> tuple[list, list]:
    """An offset axis as :meth:`SlowdownTable._interp` reads it: (the offsets [s], the span
    from each to the next [s]) as lists of floats."""
    xs = [float(x) for x in offsets]
    return xs, [b - a for a, b in zip(xs[:-1], xs[1:])]


def _weights(axis: list, x: float) -> tuple[int, float]:
    """(i, w): ``x`` clipped to ``axis`` (ascending floats) lies at (1 - w) axis[i] + w axis[i + 1]."""
    x = min(max(x, axis[0]), axis[-1])
    i = min(bisect.bisect_right(axis, x) - 1, len(axis) - 2)
    return i, (x - axis[i]) / (axis[i + 1] - axis[i])


def _waited(cell) -> float:
    """Seconds the sweep's one operator cycle lost giving way to the arm."""
    return cell.operator.lost_s(0, cell.time_s) if cell.operator.cycles else 0.0


class SlowdownTable:
    """Seconds lost to the safety function (module docstring).

    Arrays: ``pre`` (n_pre_slots, n_speeds, n_cts, n_pre_offsets, 4) and ``place`` (n_pairs,
    n_speeds, n_cts, n_place_offsets, 4): per row the :data:`COLUMNS`: the seconds the arm lost, the
    protective stops, the smallest separation [m] (inf where it was never measured) and
    the seconds the operator lost giving way to the arm. ``columns`` is the cell's slots a
    row: it sets the swept slots and pairs (:func:`pre_slots_for`, :func:`pairs_for`).
    """

    def __init__(self, pre: np.ndarray, place: np.ndarray, key: str, motion: HumanMotion, columns: int = 5) -> None:
        self.pre = np.asarray(pre, float)
        self.place = np.asarray(place, float)
        self.columns = int(columns)
        self.pairs, self.pre_slots = pairs_for(self.columns), pre_slots_for(self.columns)
        shape = (len(SPEEDS), len(CYCLE_TIMES))
        if (self.pre.shape != (len(self.pre_slots),) + shape + (len(PRE_OFFSETS), 4)
                or self.place.shape != (len(self.pairs),) + shape + (len(PLACE_OFFSETS), 4)):
            raise KeyError("the slowdown table's arrays have the wrong shape")
        self.key = key
        self.reach_share = float(motion.reach_share)
        """The operator's reach as a share of its cycle (``human.motion.reach_share``): a take's
        hand is in its slot that share of its cycle time after the take's offset."""
        self.boundaries = (0.0,) + motion.phase_ends
        """When a take's operator changes motion, as shares of its cycle from the take: it sets off,
        has its hand in the slot, leaves it, ends its work, has put the product down, is at rest
        (``cfg.human.motion``, :class:`twin.config.HumanMotion`)."""
        self._speeds_l, self._cts_l = [float(x) for x in SPEEDS], [float(x) for x in CYCLE_TIMES]
        self._pre_xl, self._place_xl = _axis(PRE_OFFSETS), _axis(PLACE_OFFSETS)
        self._pre_l, self._place_l = self.pre.tolist(), self.place.tolist()
        self._pre_of_column = [self._pre_l[self.pre_slot_of(c)] for c in range(self.columns)]
        """A buffer column's pre-place rows (:meth:`pre_slot_of`), looked up once."""
        self._sf_at = self._ct_at = (math.nan, (0, 0.0))  # the last SF and ct looked up, and their weights
        self._baselines: dict[tuple[float, float], tuple] = {}
        self._corners: tuple | None = None

    # -- lookup ----------------------------------------------------------------
    def _interp(self, grid: list, axis: tuple, sf: float, ct: float, delta: float,
                share: float | None = None) -> tuple:
        """The :data:`COLUMNS` at an offset, a tuple of 4 floats: bilinear in SF and ct
        (clipped to the grid), linear in the offset; the separation is the nearest offset's,
        the smallest of the corners'; a corner whose offset lies outside the offsets adds
        (0, 0, inf, 0). With a ``share`` (of the operator's cycle), each corner is read at its
        own offset, where the operator's motion that far into its cycle meets the arm as it
        does here (:meth:`pre_effect`). It runs for every take near every robot phase, so it
        works on the table as nested lists of floats."""
        if sf != self._sf_at[0]:  # a cycle's lookups share its SF, and a take's its ct
            self._sf_at = (sf, _weights(self._speeds_l, sf))
            self._corners = None
        if ct != self._ct_at[0]:
            self._ct_at = (ct, _weights(self._cts_l, ct))
            self._corners = None
        corners = self._corners
        if corners is None:  # (SF index, ct index, weight, the SF, the ct) of the four corners, in the sum's order
            (i, wi), (j, wj) = self._sf_at[1], self._ct_at[1]
            speeds, cts = self._speeds_l, self._cts_l
            corners = self._corners = tuple((a, b, wa * wb, speeds[a], cts[b])
                                            for a, wa in ((i, 1.0 - wi), (i + 1, wi))
                                            for b, wb in ((j, 1.0 - wj), (j + 1, wj)) if wa * wb)
        offsets, spans = axis
        lo, hi, last = offsets[0], offsets[-1], len(offsets) - 2
        lost = stops = wait = 0.0
        sep = math.inf
        # (Comparisons, not min(): this runs a dozen times a robot cycle, and a builtin's call
        # costs more than the arithmetic; ``x if x < y`` keeps min()'s choice, NaN included.
        # ``u`` is ``1.0 - wk`` and ``spans[k]`` ``offsets[k + 1] - offsets[k]``, computed once:
        # the same floats.)
        right = bisect.bisect_right
        if share is None:
            if not lo <= delta <= hi:
                return lost, stops, sep, wait
            k = right(offsets, delta) - 1
            if k > last:
                k = last
            wk = (delta - offsets[k]) / spans[k]
            u = 1.0 - wk
            near = k + 1 if wk > 0.5 else k
            for a, b, w, _, _ in corners:
                row = grid[a][b]
                r0, r1 = row[k], row[k + 1]
                lost += w * (u * r0[0] + wk * r1[0])
                stops += w * (u * r0[1] + wk * r1[1])
                wait += w * (u * r0[3] + wk * r1[3])
                s = row[near][2]
                if s < sep:
                    sep = s
            return lost, stops, sep, wait
        f = share
        first, last_speed = self._speeds_l[0], self._speeds_l[-1]
        hand = first if first > sf else sf  # min(max(sf, first), last_speed), as the builtins choose
        if last_speed < hand:
            hand = last_speed
        hand *= delta + f * ct
        for a, b, w, speed, cycle in corners:
            d = hand / speed - f * cycle
            if lo <= d <= hi:
                k = right(offsets, d) - 1
                if k > last:
                    k = last
                wk = (d - offsets[k]) / spans[k]
                u = 1.0 - wk
                row = grid[a][b]
                r0, r1 = row[k], row[k + 1]
                lost += w * (u * r0[0] + wk * r1[0])
                stops += w * (u * r0[1] + wk * r1[1])
                wait += w * (u * r0[3] + wk * r1[3])
                s = row[k + 1 if wk > 0.5 else k][2]
                if s < sep:
                    sep = s
        return lost, stops, sep, wait

    def pre_effect(self, sf: float, ct: float, delta: float, slot: int = 0) -> tuple:
        """The :data:`COLUMNS` of the pre-place work for a take from buffer ``slot`` ``delta``
        [s] after it began (the rows of its swept slot, :meth:`pre_slot_of`), each (SF, ct)
        corner read where its own arm and hand meet as they do here. The loss swings with
        when the hand is in its slot (the take's offset plus the reach, ``reach_share`` ct)
        against the arm's moves, whose times go as 1 / SF: so the corner (SF_a, ct_b) is read
        at the offset d with (d + reach_share ct_b) SF_a = (delta + reach_share ct) SF. Read
        at the same offset instead, corners whose swings are out of phase average them away:
        at SF 1.2 and 45 s (off both grids), the table followed the physics' swing with a
        correlation of 0.72 over 23 offsets; read in phase, 1.00."""
        return self._interp(self._pre_of_column[slot % self.columns], self._pre_xl, sf, ct, delta, self.reach_share)

    def pre_slot_of(self, slot: int) -> int:
        """The index in :attr:`pre_slots` for a take from buffer ``slot`` during the pre-place
        work: the swept slot of its column, or the nearest column's."""
        return _pre_index(self.pre_slots, slot % self.columns)

    def place_effect(self, sf: float, ct: float, delta: float, pair: int = 0, middle_s: float | None = None) -> tuple:
        """The :data:`COLUMNS` of the place for a take ``delta`` [s] after it began, arm and
        hand in :data:`PAIRS` ``pair`` (:meth:`pair_of`). Given the place's ``middle_s`` [s
        after it starts], each (SF, ct) corner is read in phase with the operator's change of
        motion (:attr:`boundaries`) nearest that middle, as :meth:`pre_effect` reads the
        reach: the change ``b`` ct after the take comes (delta + b ct) SF / SF_a into the
        corner's place. Read at the same offset instead, corners whose operators are in
        different motions average them: a take 33 s before a place at SF 1.2 has a 40 s
        operator putting down and a 50 s one at work (0.17 and 0.46 s lost). On the physics'
        own takes of an 8 h feedback day (seed 3) the places came out within -0.014..+0.016 s
        of the physics (5-95%) read at the same offset, -0.005..+0.008 s read in phase, and the
        cycles slowed by a second or more 271 and 349 against the physics' 336."""
        if middle_s is None:
            return self._interp(self._place_l[pair], self._place_xl, sf, ct, delta)
        share, gap, to_middle = 0.0, math.inf, middle_s - delta
        for b in self.boundaries:
            g = abs(b * ct - to_middle)
            if g < gap:
                share, gap = b, g
        return self._interp(self._place_l[pair], self._place_xl, sf, ct, delta, share)

    def place_baseline(self, sf: float, ct: float, pair: int = 0, at_work: bool = False) -> tuple:
        """The :data:`COLUMNS` of a place with no take near it, arm and hand in :data:`PAIRS`
        ``pair``: with the operator at rest (a take long after the place: the last offset's
        row) or, ``at_work``, still in a cycle taken more than a minute before (the row of a
        take :data:`AT_WORK_OFFSET` before the place: the operator then works at its station
        for every swept cycle time). Both rows depend on the arm's slot alone. The operator's hands at the
        work spot are nearer the front slots than at rest: at SF 1.2 a place into slot 0 lost
        0.49 s in the physics with the operator 12 s into a 45 s cycle, 0.12 s with it at rest."""
        key = (sf, ct, pair, at_work)
        found = self._baselines.get(key)
        if found is None:  # a static line asks for a handful of these all day
            if len(self._baselines) > 4096:
                self._baselines.clear()
            offset = AT_WORK_OFFSET if at_work else self._place_xl[0][-1]
            found = self._baselines[key] = self._interp(self._place_l[pair], self._place_xl, sf, ct, offset)
        return found

    def pair_of(self, arm_slot: int, hand_slot: int) -> int:
        """The index in :attr:`pairs` for a place into ``arm_slot`` and a take from
        ``hand_slot``, by their columns: the pair itself, else the nearest one, the hand as far
        and on the same side of the arm first, then the arm's column nearest."""
        return _pair_index(self.pairs, arm_slot % self.columns, hand_slot % self.columns)

    # -- storage -----------------------------------------------------------------
    @staticmethod
    def key_for(cfg: TwinConfig, mjcf: Path | None = None, cell: CellSpec | None = None,
                method: str = "physics") -> str:
        """Hash of the cycle table's key (physics, cell, motion, drive, process), the safety
        parameters, the operator's phase shares, the sweep and its method (:data:`METHODS`)."""
        from twin.robot.table import CycleTable

        if method not in METHODS:
            raise TwinError(f"unknown sweep method {method!r}; use one of {', '.join(METHODS)}")
        cell = cell or config_cell(cfg)
        h = hashlib.sha256()
        h.update(CycleTable.key_for(cell, motion_params(cfg, cell), cfg.energy, cfg.process, mjcf).encode())
        h.update(repr((dataclasses.astuple(cfg.safety), dataclasses.astuple(cell.arm().stopping), dataclasses.astuple(cfg.human.motion), SPEEDS,
                       CYCLE_TIMES, pairs_for(cell.buffer.columns), pre_slots_for(cell.buffer.columns),
                       PRE_OFFSETS, PLACE_OFFSETS, _FORMAT)).encode())
        if method != "physics":
            h.update(f"{method}:{_REPLAY_FORMAT}".encode())
        return h.hexdigest()[:16]

    @staticmethod
    def sweep_eta(cfg: TwinConfig, cell: CellSpec, method: str = "physics", workers: int | None = None) -> str:
        """The estimated wall time of the sweep by ``method`` (:mod:`twin.robot.sweeps`)."""
        from twin.robot.sweeps import REPLAY_COST, SAFETY_COST, routine_seconds, routine_seconds_of_place, sweep_eta

        params = motion_params(cfg, cell)
        columns = cell.buffer.columns
        stepped = 0.0
        for sf in SPEEDS:
            moves, _ = routine_seconds(cell, params, sf)
            place = routine_seconds_of_place(cell, params, sf)
            stepped += len(CYCLE_TIMES) * (len(pre_slots_for(columns)) * len(PRE_OFFSETS) * (moves - place)
                                           + len(pairs_for(columns)) * len(PLACE_OFFSETS) * place)
        cost = SAFETY_COST if method == "physics" else REPLAY_COST
        return sweep_eta(stepped, cell, params, len(SPEEDS) * len(CYCLE_TIMES), cost, workers)

    @classmethod
    def path_for(cls, key: str, directory: Path | None = None) -> Path:
        """Where the table ``key`` lies (committed, the user's cache, or ``directory``)."""
        from twin.robot.table import calibration_path

        return calibration_path(f"safety_slowdown-{key}.npz", directory)

    @classmethod
    def load_or_build(cls, cfg: TwinConfig, mjcf: Path | None = None, directory: Path | None = None,
                      progress=None, cell: CellSpec | None = None, method: str | None = None,
                      workers: int | None = None) -> "SlowdownTable":
        """The table for this config, from disk (committed, or the user's cache) or swept anew;
        ``progress`` is a callable given a one-line message (its size and ETA) before a sweep.

        ``method`` None takes the physics' table where one is on disk, else the kinematic
        replay's, swept if need be (:mod:`twin.robot.replay`: minutes, not the physics' hour);
        ``physics`` or ``replay`` asks for that one. A file on disk is read only if it is all
        this twin's table of the key (:meth:`load`); a cached one that is not is swept again
        (the announcement says why), a committed one refused in one :class:`TwinError` line
        naming ``twin cell tables``, never swept over."""
        from twin.robot.table import REBUILD, TABLE_DIR, TableUnreadable, unreadable_message

        cell = cell or config_cell(cfg)
        if method is None:
            physics = cls.path_for(cls.key_for(cfg, mjcf, cell, "physics"), directory)
            method = "physics" if physics.is_file() else "replay"
        key = cls.key_for(cfg, mjcf, cell, method)
        path = cls.path_for(key, directory)
        columns = cell.buffer.columns
        replaced = ""
        if path.is_file():
            try:
                return cls._read(path, key, cfg.human.motion, columns)
            except TableUnreadable as exc:
                if path.parent == TABLE_DIR:  # never swept over: the committed table is the one to mend
                    rebuild = f"{REBUILD} --cell {cell.name}" + ("" if method == "physics" else f" --method {method}")
                    raise TwinError(unreadable_message("slowdown table", path, str(exc), rebuild)) from None
                replaced = f", replacing a table that {exc}"  # a cached one is swept again below
        # A sweep is always announced, --quiet included: twin.progress.notice where no callable is given.
        from twin.progress import notice

        rows = len(pre_slots_for(columns)) * len(PRE_OFFSETS) + len(pairs_for(columns)) * len(PLACE_OFFSETS)
        (progress or notice)(f"sweeping the cell {cell.name}'s safety slowdown by {METHOD_WORDS[method]} "
                             f"({len(SPEEDS)} speeds x {len(CYCLE_TIMES)} operator cycle times x {rows} offsets "
                             f"and slots, {cls.sweep_eta(cfg, cell, method, workers)}; written to {path}{replaced})")
        table = cls.build(cfg, mjcf, workers=workers, progress=True, cell=cell, method=method)
        path.parent.mkdir(parents=True, exist_ok=True)
        table.save(path)
        return table

    @staticmethod
    @functools.lru_cache(maxsize=64)
    def schema(key: str, columns: int = 5) -> dict:
        """The ``schema`` entry of the slowdown table ``key`` of a cell with ``columns`` slots a
        row (:func:`twin.robot.table.table_schema`): ``pre`` (pre_slot, speed, operator_ct,
        pre_offset, column) and ``place`` (pair, speed, operator_ct, place_offset, column), the
        :data:`COLUMNS` along the last axis with their :data:`UNITS`, and the values along the
        other axes (the slots, the pairs (arm's slot, hand's slot), :data:`SPEEDS`,
        :data:`CYCLE_TIMES` [s], :data:`PRE_OFFSETS` and :data:`PLACE_OFFSETS` [s]). Shared: not to
        be changed."""
        import json

        from twin.robot.table import table_schema

        axes = {"pre_slot": list(pre_slots_for(columns)), "pair": [list(p) for p in pairs_for(columns)],
                "speed": list(SPEEDS), "operator_ct": list(CYCLE_TIMES), "pre_offset": list(PRE_OFFSETS),
                "place_offset": list(PLACE_OFFSETS)}
        found = table_schema("safety_slowdown", key,
                             {"pre": ["pre_slot", "speed", "operator_ct", "pre_offset", "column"],
                              "place": ["pair", "speed", "operator_ct", "place_offset", "column"]}, UNITS, axes)
        return json.loads(json.dumps(found))  # as it reads back from a file: lists, not tuples

    def save(self, path: Path) -> None:
        """Write the table to ``path`` (``.npz``, atomically): ``pre``, ``place`` and what they are
        (``twin_table_version``, ``schema``: :func:`twin.robot.table.table_entries`)."""
        from twin.io import write_bytes_atomic
        from twin.robot.table import table_entries

        entries = {"pre": self.pre, "place": self.place, **table_entries(self.schema(self.key, self.columns))}
        write_bytes_atomic(path, lambda f: np.savez(f, **entries))

    @classmethod
    def _read(cls, path: Path, key: str, motion: HumanMotion, columns: int) -> "SlowdownTable":
        from twin.robot.table import read_table

        grid = (len(SPEEDS), len(CYCLE_TIMES))
        z = read_table(path, cls.schema(key, columns),
                       {"pre": (len(pre_slots_for(columns)),) + grid + (len(PRE_OFFSETS), len(COLUMNS)),
                        "place": (len(pairs_for(columns)),) + grid + (len(PLACE_OFFSETS), len(COLUMNS))})
        return cls(z["pre"], z["place"], key, motion, columns)

    @classmethod
    def load(cls, path: Path, motion: HumanMotion, columns: int = 5, key: str | None = None,
             rebuild: str = "twin cell tables") -> "SlowdownTable":
        """The slowdown table in the file ``path`` (``safety_slowdown-<key>.npz``; ``key`` by
        default from its name) of a cell with ``columns`` slots a row and the operator's
        ``motion``, once it is all this twin's table of that key
        (:func:`twin.robot.table.read_table`); else a one-line :class:`TwinError` naming
        ``rebuild``, the command that sweeps it again. :meth:`load_or_build` finds the file and
        sweeps a missing or stale cached one itself."""
        from twin.robot.table import TableUnreadable, unreadable_message

        path = Path(path)
        key = key or path.stem.removeprefix("safety_slowdown-")
        try:
            return cls._read(path, key, motion, columns)
        except TableUnreadable as exc:
            raise TwinError(unreadable_message("slowdown table", path, str(exc), rebuild)) from None

    @classmethod
    def build(cls, cfg: TwinConfig, mjcf: Path | None = None, workers: int | None = None,
              progress: bool = False, cell: CellSpec | None = None, method: str = "physics") -> "SlowdownTable":
        """Sweep the physics (or replay it kinematically, ``method = "replay"``), one job per (SF,
        operator cycle time) on Ray (:func:`twin.parallel.map_jobs`), a bar with its ETA on a terminal."""
        from twin.config import config_to_dict
        from twin.parallel import map_jobs
        from twin.progress import bar

        if cfg.safety.mode == "off":
            raise TwinError("the safety slowdown is swept for a safety mode; [safety] mode is off")
        if method not in METHODS:
            raise TwinError(f"unknown sweep method {method!r}; use one of {', '.join(METHODS)}")
        from twin.robot.cellcheck import require_clean

        cell = cell or config_cell(cfg)
        require_clean(cell, motion_params(cfg, cell))
        columns = cell.buffer.columns
        n_pre, n_pairs = len(pre_slots_for(columns)), len(pairs_for(columns))
        jobs = [(cell, None if mjcf is None else str(mjcf), config_to_dict(cfg), i, j, method)
                for i in range(len(SPEEDS)) for j in range(len(CYCLE_TIMES))]
        pre = np.zeros((n_pre, len(SPEEDS), len(CYCLE_TIMES), len(PRE_OFFSETS), len(COLUMNS)))
        place = np.zeros((n_pairs, len(SPEEDS), len(CYCLE_TIMES), len(PLACE_OFFSETS), len(COLUMNS)))
        with bar(len(jobs), f"slowdown sweep ({method})", unit="run", progress=progress) as b:
            for i, j, p_pre, p_place in map_jobs(_sweep_one, jobs, workers):
                pre[:, i, j], place[:, i, j] = p_pre, p_place
                b.update(1)
        return cls(pre, place, cls.key_for(cfg, mjcf, cell, method), cfg.human.motion, columns)
