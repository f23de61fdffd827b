"""The physics cell's seams: listeners, the product pool, the success checks,
the read-only state view, and the defaults that live in one place."""

import ast
import dataclasses
import inspect
import itertools
import subprocess
import sys
from types import SimpleNamespace

import mujoco
import numpy as np
import pytest

from twin.cell import catalogue, names
from twin.cell.spec import ToleranceSpec, load_cell
from twin.errors import TwinError
from twin.motion.params import CELL_SF_MAX, CELL_SF_MIN, MotionParams
from twin.motion.routine import RECOVER
from twin.robot.listeners import HOOKS, StepListener, bound_hooks
from twin.robot.physics import CellState, PhysicsCell

from helpers import with_check

CELL = load_cell()
OPERATIONS = tuple(op.name for op in CELL.operation)
NAMES = names.cell_names(CELL)


class Recorder(StepListener):
    """Logs every hook call, and what the cell looked like at it."""

    def __init__(self):
        self.calls = []
        self.step_times = []

    def before_move(self, cell, ctrl_rows, suction, substeps):
        self.calls.append(("before_move", len(ctrl_rows), suction, substeps, cell.operation, cell.move))
        assert ctrl_rows.shape[1:] == (6,) and not ctrl_rows.flags.writeable

    def after_step(self, cell):
        self.step_times.append(cell.data.time)

    def after_move(self, cell, rows_stepped):
        self.calls.append(("after_move", rows_stepped))

    def on_wait(self, cell, t_from, t_to):
        self.calls.append(("on_wait", t_from, t_to, cell.data.time, cell.operation))

    def after_operation(self, cell, name, duration_s, fault):
        self.calls.append(("after_operation", name, duration_s, fault))


@pytest.fixture
def listened(cell):
    rec = Recorder()
    cell.add_listener(rec)
    yield cell, rec
    cell.remove_listener(rec)


def test_listeners_see_every_control_step_move_wait_and_operation(listened):
    cell, rec = listened
    report = cell.run_cycle(1.0, np.random.default_rng(0), 0)
    substeps = round(cell.params.control_dt / cell.model.opt.timestep)
    # after_step once per control row, each after that row's physics steps.
    assert len(rec.step_times) * substeps == cell.physics_steps
    dt = np.diff(rec.step_times)
    assert np.all(dt > 0)
    stepped = np.isclose(dt, cell.params.control_dt)
    assert stepped.sum() == len(dt) - 1  # every gap is one control period but the cure's jump
    # before_move / after_move bracket every move; their rows add up to the steps.
    moves = [c for c in rec.calls if c[0] in ("before_move", "after_move")]
    assert [c[0] for c in moves] == ["before_move", "after_move"] * (len(moves) // 2)
    assert sum(c[1] for c in moves if c[0] == "after_move") * substeps == cell.physics_steps
    assert all(c[3] == substeps for c in moves if c[0] == "before_move")
    assert {c[5] for c in moves if c[0] == "before_move"} >= {"settle", "glue bead", "press cap"}
    # One after_operation per reported operation, with its duration, and no fault.
    ops = [c for c in rec.calls if c[0] == "after_operation"]
    assert [(c[1], c[2]) for c in ops] == [(op.name, op.duration_s) for op in report.operations]
    assert all(c[3] is None for c in ops)
    # The cure is a clock jump: on_wait before the clock moves, during the cure.
    (wait,) = [c for c in rec.calls if c[0] == "on_wait"]
    assert wait[2] - wait[1] == pytest.approx(cell.params.cure_s) and wait[3] == wait[1] and wait[4] == "cure"
    # Moves carry their operation's name while they run; nothing runs afterwards.
    assert {c[4] for c in moves if c[0] == "before_move"} == {"pick_upstream", "pick_component", "join",
                                                              "glue", "place"}
    assert cell.operation is None and cell.move is None


def test_a_listener_changes_nothing(cell):
    def run(listener):
        cell.reset()
        if listener is not None:
            cell.add_listener(listener)
        try:
            rng = np.random.default_rng(5)
            out = [[(op.name, op.duration_s) for op in cell.run_cycle(1.4, rng, k).operations] for k in range(2)]
            return out, cell.data.qpos.copy(), cell.physics_steps
        finally:
            if listener is not None:
                cell.remove_listener(listener)

    bare, heard = run(None), run(Recorder())
    assert bare[0] == heard[0] and np.array_equal(bare[1], heard[1]) and bare[2] == heard[2]


def test_only_overridden_hooks_are_called_and_any_object_can_listen(cell):
    class OnlyOps(StepListener):
        def after_operation(self, cell, name, duration_s, fault):
            pass

    only = OnlyOps()
    assert bound_hooks([only], "after_step") == () and len(bound_hooks([only], "after_operation")) == 1
    seen = []
    duck = SimpleNamespace(after_operation=lambda c, name, d, fault: seen.append(name))
    cell.add_listener(only)
    cell.add_listener(duck)
    try:
        assert cell.listeners == (only, duck)
        # The cell's own meters come first; a listener adds only the hooks it overrides.
        meters = bound_hooks(cell._meters, "after_step")
        assert cell._hooks["after_step"] == meters
        assert len(cell._hooks["after_operation"]) == len(bound_hooks(cell._meters, "after_operation")) + 2
        cell.run_cycle(1.0, np.random.default_rng(0), 0)
    finally:
        cell.remove_listener(only)
        cell.remove_listener(duck)
    assert seen == list(OPERATIONS)
    assert cell.listeners == () and all(cell._hooks[h] == bound_hooks(cell._meters, h) for h in HOOKS)
    with pytest.raises(ValueError):
        cell.remove_listener(duck)
    with pytest.raises(ValueError, match="unknown listener hook"):
        bound_hooks([only], "before_step")


def test_the_same_listener_is_refused_twice(cell):
    rec = Recorder()
    cell.add_listener(rec)
    try:
        with pytest.raises(ValueError, match="already"):
            cell.add_listener(rec)
    finally:
        cell.remove_listener(rec)


def test_a_scrapped_cycle_reports_its_fault_to_listeners_and_the_cell_files_checks_are_used():
    # A slot tolerance of 1 um cannot be met: the place check fails, and the cycle is scrapped.
    cell = PhysicsCell(cell=with_check(CELL, "place", xy_tolerance_m=1e-6))
    rec = Recorder()
    cell.add_listener(rec)
    report = cell.run_cycle(1.0, np.random.default_rng(0), 3)
    assert report.scrapped and "buffer slot 3" in report.fault
    ops = [c for c in rec.calls if c[0] == "after_operation"]
    assert [c[1] for c in ops] == list(OPERATIONS) + [RECOVER]
    assert ops[-2][3] == report.fault and ops[-1][3] is None
    assert len(cell.pool.free) == cell.pool.size


def test_the_frame_clock_keeps_frames_across_steps_and_waits():
    from twin.render.record import FrameClock

    data = SimpleNamespace(time=0.0, qpos=np.zeros(3))
    cell = SimpleNamespace(data=data)
    clock = FrameClock(0.125, 0.25, 6)  # frames at 0.125, 0.375, ..., 1.375 s (exact in binary)
    for k in range(1, 21):  # control steps of 1/32 s, to 0.625 s
        data.time, data.qpos = k / 32, np.full(3, k)
        clock.after_step(cell)
    assert clock.k == 3 and [s[0] for s in clock.states] == [4, 12, 20]
    clock.on_wait(cell, 0.625, 1.2)  # a jump over the frames at 0.875 and 1.125 s
    assert clock.k == 5 and [s[0] for s in clock.states[3:]] == [20, 20]
    assert not clock.done and clock.next_t == 1.375


def test_the_state_is_a_read_only_snapshot(cell):
    rng = np.random.default_rng(1)
    cell.run_cycle(1.0, rng, 2)
    state = cell.state()
    assert isinstance(state, CellState) and state.current is None and state.at_human is None
    assert dict(state.slots) == {2: dict(cell.slots)[2]}
    with pytest.raises(TypeError):
        state.slots[4] = 0
    with pytest.raises(dataclasses.FrozenInstanceError):
        state.current = 1
    for attribute in ("current", "slots", "at_human"):
        with pytest.raises(AttributeError):
            setattr(cell, attribute, None)
    with pytest.raises(TypeError):
        cell.slots[4] = 0
    cell.take_from_buffer(2)
    assert dict(state.slots) == {2: cell.at_human}  # the snapshot kept its instant
    assert cell.state().at_human == cell.at_human and dict(cell.state().slots) == {}


def test_the_pool_takes_parks_and_poses_products(cell):
    pool = cell.pool
    size = CELL.pool_size
    assert pool.size == size == CELL.buffer.slots + CELL.product.in_flight
    assert pool.free == tuple(range(size))
    index = pool.take()
    assert index == 0 and pool.free == tuple(range(1, size))
    pool.put(index, {"housing": ([0.1, 0.2, 0.9], np.pi / 2), "cap": ([0.3, 0.4, 0.9], 0.0)})
    housing, cap = pool.positions(index)
    assert np.allclose(housing, [0.1, 0.2, 0.9]) and np.allclose(cap, [0.3, 0.4, 0.9])
    assert np.allclose(pool.quat(index), [np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)])
    q = pool.qpos(index)
    other = mujoco.MjData(cell.model)
    pool.set_qpos(index, q, other)
    assert np.array_equal(pool.qpos(index, other), q)
    pool.engage(index, "join")
    assert pool.engaged(index)
    pool.park(index)
    assert not pool.engaged(index) and np.array_equal(pool.qpos(index), pool.parked_qpos(index))
    assert pool.free[-1] == index
    for _ in range(size):
        pool.take()
    with pytest.raises(TwinError, match=f"all {size} pool products are in use"):
        pool.take()


def test_every_success_tolerance_is_a_documented_frozen_field_and_the_cell_file_gives_them():
    tree = ast.parse(inspect.getsource(ToleranceSpec))
    body = tree.body[0].body
    documented = {
        stmt.target.id
        for stmt, nxt in itertools.pairwise(body)
        if isinstance(stmt, ast.AnnAssign) and isinstance(nxt, ast.Expr) and isinstance(nxt.value, ast.Constant)
    }
    fields = {f.name for f in dataclasses.fields(ToleranceSpec)}
    assert fields == documented and len(fields) >= 6
    tol = CELL.tolerances
    checks = {op.name: op.check for op in CELL.operation}
    assert (tol.seat_xy_m, tol.seat_z_m, checks["pick_upstream"].xy_tolerance_m, checks["place"].xy_tolerance_m,
            tol.rest_z_m, tol.upright_deg, tol.held_m) == (0.002, 0.0015, 0.003, 0.010, 0.002, 5.0, 0.003)
    with pytest.raises(dataclasses.FrozenInstanceError):
        tol.seat_xy_m = 1.0


def test_defaults_live_in_the_cell_file():
    from twin.config import RobotConfig, load_config
    from twin.robot.table import speed_grid

    params = MotionParams.of(CELL)
    assert params == MotionParams()  # MotionParams' defaults are the default cell's
    assert RobotConfig().time_scale is None and RobotConfig().cure_s is None  # the cell's, filled in on loading
    cfg = load_config()
    assert cfg.robot.time_scale == params.time_scale == CELL.motion.time_scale
    assert cfg.robot.cure_s == params.cure_s == 12.0
    assert (params.cell_sf_min, params.cell_sf_max) == (CELL_SF_MIN, CELL_SF_MAX) == (0.5, 3.0)
    grid = speed_grid(params)
    assert grid[0] == CELL_SF_MIN and grid[-1] == CELL_SF_MAX and len(grid) == 26
    assert not hasattr(params, "speed_min")  # the controller's range is the config's robot.speed_min
    assert OPERATIONS == ("pick_upstream", "pick_component", "join", "glue", "cure", "place")


def test_the_config_loads_without_mujoco():
    code = ("import sys, twin.config, twin.motion.params; "
            "assert 'mujoco' not in sys.modules and 'mink' not in sys.modules, sorted(sys.modules)")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_one_function_attaches_arm_and_gripper_for_the_cell_and_the_ik():
    from twin.cell.compose import attach_arm_and_gripper
    from twin.motion.ik import _arm_model

    robot, tool = catalogue.robot("ur5e"), catalogue.tool("vacuum_cup")
    spec = mujoco.MjSpec.from_string("<mujoco><worldbody><site name='mount'/></worldbody></mujoco>")
    attach_arm_and_gripper(spec, "mount", robot, tool)
    mine, ik = spec.compile(), _arm_model(robot, tool)
    assert (mine.nq, mine.nbody, mine.ngeom, mine.nu) == (ik.nq, ik.nbody, ik.ngeom, ik.nu)
    for j in NAMES.arm_joints:
        assert mine.joint(j).id == ik.joint(j).id
    assert mine.site(NAMES.tcp_site).id == ik.site(NAMES.tcp_site).id


def test_the_bench_trace_replays_the_twins_steps(cell):
    from twin.bench.cell import StepTrace, _replay

    trace = StepTrace()
    cell.add_listener(trace)
    try:
        cell.run_cycle(1.0, np.random.default_rng(0), 0)
    finally:
        cell.remove_listener(trace)
    _, steps = _replay(cell, trace.moves)
    assert steps == cell.physics_steps
