"""Listeners on the physics cell: code that watches the stepping without being part of it.

In the spirit of dm_control's ``composer.Task.before_step`` / ``after_step``, a
:class:`~twin.robot.physics.PhysicsCell` keeps one list of listeners
(``cell.add_listener(l)`` / ``cell.remove_listener(l)``) and calls them around
each control step and at the boundaries of moves, waits and operations. The
renderer's frame clock (:class:`twin.render.record.FrameClock`) and the step
trace of ``twin bench`` (:class:`twin.bench.cell.StepTrace`) are listeners; checks
that need the physics every control step (energy, the glue bead, the press
force, parts separating) are meant to be listeners too.

A cell runs a move as rows of arm setpoints, one every ``control_dt``; each row
is held for ``substeps`` physics steps (one ``mj_step(nstep=substeps)``). The
hooks, all optional:

* ``before_move(cell, ctrl_rows, suction, substeps)``: a move is about to be
  stepped; ``ctrl_rows`` (N, n_joints) are its arm servo setpoints [rad] (read-only),
  ``suction`` the suction command held through it (0..1). A settle (holding
  the goal until the arm is at rest) passes the goal repeated for its whole
  timeout and may stop earlier; ``after_move`` says how many rows ran.
* ``after_step(cell)``: after each row's ``substeps`` physics steps; ``cell.data``
  holds the new state (``cell.data.time`` the new clock).
* ``after_move(cell, rows_stepped)``: the move is over, after ``rows_stepped``
  rows (0 for a settle that found the arm already at rest).
* ``on_wait(cell, t_from, t_to)``: the clock jumps from ``t_from`` to ``t_to``
  [s] without stepping (the cure, a blocked wait); nothing moves, and
  ``cell.data.time`` is still ``t_from`` during the call.
* ``after_operation(cell, name, duration_s, fault)``: an operation of the cycle
  report ended (``name`` one of the cell file's operations, or
  :data:`~twin.motion.routine.RECOVER` / :data:`~twin.motion.routine.REJECT`), taking
  ``duration_s`` [s]; ``fault`` is the reason the cycle is scrapped, or None.

While a cycle runs, ``cell.operation``, ``cell.move`` and ``cell.move_role`` name the
operation, the move being stepped and what the meters watch it for. Listeners read the
cell through :class:`CellView`, the part of a physics cell a hook may use (as dm_control's
hooks receive ``physics``); they must not change its data (a cycle must come out the same
with or without them). A listener added or removed from inside a hook takes effect at the
next move.

When no listener is present the cell steps exactly as it would without this
module: the per-row loop is the bare ``ctrl[arm] = row; mj_step(...)``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol

import numpy as np

__all__ = ["StepListener", "CellView", "HOOKS", "bound_hooks"]


class CellView(Protocol):
    """What a listener's hook may read of the cell that calls it
    (:class:`twin.robot.physics.PhysicsCell` is one)."""

    model: Any
    """The cell's ``mujoco.MjModel``."""
    data: Any
    """The cell's ``mujoco.MjData``."""
    params: Any
    """The routine's :class:`~twin.motion.params.MotionParams`."""
    pool: Any
    """The product pool (:class:`~twin.robot.pool.ProductPool`)."""

    @property
    def operation(self) -> str | None: ...

    @property
    def move(self) -> str | None: ...

    @property
    def move_role(self) -> str: ...

    @property
    def current(self) -> int | None: ...

    @property
    def time_s(self) -> float: ...

HOOKS = ("before_move", "after_step", "after_move", "on_wait", "after_operation")
"""The hooks a listener may have, in the order of :class:`StepListener`'s methods."""


class StepListener:
    """Base class of a listener; every hook is a no-op, override those you need.

    A listener need not derive from this class: any object with some of the
    :data:`HOOKS` methods works. The cell calls only the hooks a listener
    overrides, so a listener that needs only ``after_operation`` adds nothing
    to the per-step loop.
    """

    def before_move(self, cell: CellView, ctrl_rows: np.ndarray, suction: float, substeps: int) -> None:
        """A move of ``ctrl_rows`` (N, n_joints) [rad] at ``suction`` is about to be stepped."""

    def after_step(self, cell: CellView) -> None:
        """One row's ``substeps`` physics steps are done; ``cell.data`` is the new state."""

    def after_move(self, cell: CellView, rows_stepped: int) -> None:
        """The move is over after ``rows_stepped`` rows."""

    def on_wait(self, cell: CellView, t_from: float, t_to: float) -> None:
        """The clock jumps from ``t_from`` to ``t_to`` [s] with nothing moving."""

    def after_operation(self, cell: CellView, name: str, duration_s: float, fault: str | None) -> None:
        """Operation ``name`` ended after ``duration_s`` [s]; ``fault`` if it scraps the cycle."""


def bound_hooks(listeners, hook: str) -> tuple[Callable, ...]:
    """The bound ``hook`` methods of ``listeners``, in order, leaving out
    listeners that lack it or inherit :class:`StepListener`'s no-op."""
    if hook not in HOOKS:
        raise ValueError(f"unknown listener hook {hook!r}; the hooks are {', '.join(HOOKS)}")
    noop = getattr(StepListener, hook)
    out = []
    for listener in listeners:
        if getattr(type(listener), hook, None) is noop:
            continue
        bound = getattr(listener, hook, None)
        if callable(bound):
            out.append(bound)
    return tuple(out)
