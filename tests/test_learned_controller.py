"""The learned controller's parts: the buffer-target actions on top of the feedback, the cost
reward, configs that extend configs, and TensorBoard event files of training."""

import struct

import numpy as np
import pytest

from twin.config import load_config
from twin.control.controllers import FeedbackController
from twin.control.registry import make_controller
from twin.dqn.policy import load_policy_controller
from twin.env.envs import GymWorkCell
from twin.env.mdp import WorkCellMDP, n_actions
from twin.errors import TwinError
from twin.experiments.train import train
from twin.line.report import line_report
from twin.line.sim import Line
from twin.robot.backends import CalibratedBackend, cycle_table
from twin.tensorboard import EVENT_FILE, crc32c, read_scalars, write_scalars

from helpers import read_run_state, resave_policy, write_run_state

REALISTIC = "twin/configs/realistic.toml"
TARGETS = {"rl": {"action": "buffer_target", "buffer_targets": [0.0, 5.0, 10.0]}}
SHORT = {"line": {"shift_hours": 0.25}, "dqn": {"episodes": 3, "checkpoint_every": 1, "batch_size": 8,
                                                "target_sync": 20}}


def test_a_constant_buffer_target_action_is_the_feedback_controller(calibrated):
    """Holding the action whose target is the feedback's own plays the feedback's day exactly."""
    cfg = load_config(REALISTIC, overrides={**TARGETS, "feedback": {"buffer_target": 5.0}})
    assert n_actions(cfg) == 3 and GymWorkCell(cfg).action_space.n == 3
    mdp = WorkCellMDP(cfg, calibrated, seed=0)
    mdp.reset(0)
    done, speeds = False, []
    while not done:
        _, _, done = mdp.step(1)
        speeds.append(mdp.speed)
    reference = FeedbackController(cfg, calibrated.table)
    line = Line(mdp.line.cfg, calibrated, np.random.default_rng([0, 0]), days=1, trace=True)
    line.run(reference)
    robot = [r.speed_factor for r in line.trace if r.station == "robot"]
    assert speeds[:len(robot)] == robot
    assert mdp.line.counters.finished == line.counters.finished


def test_a_higher_buffer_target_keeps_a_fuller_buffer_and_the_process_window(calibrated):
    cfg = load_config(REALISTIC, overrides=TARGETS)
    mean_buffer = {}
    for action in (0, 2):
        mdp = WorkCellMDP(cfg, calibrated, seed=1)
        mdp.reset(0)
        seen, done = [], False
        while not done:
            obs, _, done = mdp.step(action)
            seen.append(obs[6])
            assert mdp.speed <= calibrated.table.window_edge_sf + 1e-12  # never past the window
        mean_buffer[action] = np.mean(seen)
        assert mdp.line.counters.scrapped == 0
    assert mean_buffer[2] > mean_buffer[0] + 1.0
    with pytest.raises(TwinError, match="outside 0 .. 2"):
        mdp.reset(1)
        mdp.step(3)


def test_the_cost_reward_sums_to_the_days_value_less_its_cost(calibrated):
    """sum(r) = good products - (energy + robot blocked + operator idle + scrap) [EUR] / good_product_eur;
    the robot's starved time (upstream stoppages) is no cycle's choice and no cycle's cost."""
    cfg = load_config(REALISTIC, overrides={**TARGETS, "rl": {**TARGETS["rl"], "reward": "cost"}})
    mdp = WorkCellMDP(cfg, calibrated, seed=2)
    mdp.reset(0)
    total, done, rng = 0.0, False, np.random.default_rng(0)
    while not done:
        _, r, done = mdp.step(int(rng.integers(3)))
        assert r <= 1.0
        total += r
    t = line_report(mdp.line)["totals"]
    c = cfg.cost
    cost = (t["energy_kwh"] * c.energy_eur_per_kwh + (t["robot_idle_s"] - t["robot_starved_s"]) / 3600
            * c.robot_idle_eur_per_h + t["human_idle_s"] / 3600 * c.operator_idle_eur_per_h
            + t["scrapped"] * c.scrap_eur_per_part)
    assert t["robot_starved_s"] > 0 and t["human_idle_s"] > 0  # the day had stoppages and starved operators
    # the operator's idle after the robot's last booked cycle is no cycle's: at most a cycle's worth
    assert total == pytest.approx(t["good_products"] - cost / cfg.rl.good_product_eur, abs=2.0)


def test_a_trained_buffer_target_policy_loads_acts_and_refuses_a_tampered_layout(tmp_path):
    cfg = load_config(overrides={**SHORT, **TARGETS, "rl": {**TARGETS["rl"], "reward": "cost"}})
    run = tmp_path / "run"
    train(cfg, run, seed=0, progress=False)
    table = cycle_table(cfg)
    policy = make_controller(str(run), load_config(), table)  # evaluated under another config
    assert policy.actions.targets == (0.0, 5.0, 10.0) and policy.actions.feedback is not None
    # its feedback is the one it was trained with, not the evaluating config's
    assert policy.actions.feedback._fb.buffer_gain == cfg.feedback.buffer_gain
    line = Line(cfg, CalibratedBackend(cfg, table=table), np.random.default_rng(0), days=1, trace=False)
    line.run(policy)
    assert line.counters.finished > 0
    for change, message in [({"buffer_targets": [0.0, 5.0]}, "n_actions must equal the 2 buffer_targets"),
                            ({"buffer_targets": [0.0, "nan", 1.0]}, r"buffer_targets\[1\]"),
                            ({"action": "teleport"}, "field action must be speed_step or buffer_target"),
                            ({"feedback": {"buffer_gain": -1.0, "ct_filter": 0.5}}, "feedback.buffer_gain")]:
        bad = resave_policy(run, tmp_path / f"bad_{len(message)}", manifest=change)
        with pytest.raises(TwinError, match=message):
            load_policy_controller(bad, cfg)


def test_a_config_extends_another_and_bad_chains_are_one_line_errors(tmp_path):
    learner = load_config("twin/configs/realistic_learner.toml")
    realistic = load_config(REALISTIC)
    assert learner.line == realistic.line and learner.safety == realistic.safety
    assert learner.rl.action == "buffer_target" and realistic.rl.action == "speed_step"
    (tmp_path / "b.toml").write_text('extends = "a.toml"\n')
    for name, text, message in [("a", 'extends = "b.toml"\n', "extends back to it"),
                                ("c", 'extends = "missing.toml"\n', "missing.toml.*is not a file"),
                                ("d", "extends = 3\n", "extends must be the path"),
                                ("e", "[rl]\nbuffer_targets = [1.0]\n", "give 2 to 16 buffer targets")]:
        (tmp_path / f"{name}.toml").write_text(text)
        with pytest.raises(TwinError, match=message):
            load_config(tmp_path / f"{name}.toml")


def test_event_files_round_trip_and_damage_is_refused(tmp_path):
    assert crc32c(b"123456789") == 0xE3069283  # the CRC-32C check value
    path = tmp_path / EVENT_FILE
    write_scalars(path, [(0, 10.0, {"a": 1.5, "b": None}), (1, 11.0, {"a": -2.0, "b": float("nan")}),
                         (2, 12.0, {"b": 3.0})], start_time=9.0)
    assert read_scalars(path) == {"a": [(0, 1.5), (1, -2.0)], "b": [(2, 3.0)]}
    data = bytearray(path.read_bytes())
    data[-6] ^= 0xFF
    path.write_bytes(bytes(data))
    with pytest.raises(TwinError, match="damaged at record 3.*bad data CRC"):
        read_scalars(path)
    path.write_bytes(bytes(data[:-3]))
    with pytest.raises(TwinError, match="damaged at record 3"):
        read_scalars(path)


@pytest.mark.slow
def test_training_writes_tensorboard_scalars_equal_to_its_metrics(tmp_path):
    import csv

    cfg = load_config(overrides={**SHORT, "rl": {"audit_every": 2}})
    run = tmp_path / "run"
    train(cfg, run, seed=4, progress=False)
    with open(run / "metrics.csv", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    scalars = read_scalars(run / EVENT_FILE)
    for key in ("score", "products", "robot_idle_s", "human_idle_s", "energy_kwh", "defects", "epsilon", "loss"):
        got = scalars[f"train/{key}"]
        assert [s for s, _ in got] == [0, 1, 2]
        want = [float(r[key]) for r in rows]
        assert [v for _, v in got] == pytest.approx([struct.unpack("<f", struct.pack("<f", w))[0] for w in want])
    assert all(float(r["energy_kwh"]) > 0 for r in rows)
    assert [s for s, _ in scalars["audit/ct_drift"]] == [1]  # the audit after the second episode
    assert [v for _, v in scalars["train/idle_s"]] == pytest.approx(
        [float(r["robot_idle_s"]) + float(r["human_idle_s"]) for r in rows], rel=1e-6)


def test_a_checkpoint_from_before_the_energy_metrics_resumes(tmp_path):
    cfg = load_config(overrides=SHORT)
    run = tmp_path / "run"
    train(cfg, run, seed=5, progress=False, stop_after=1)
    ck = read_run_state(run)
    ck["metrics"] = [{k: v for k, v in r.items() if k not in ("energy_kwh", "defects")} for r in ck["metrics"]]
    write_run_state(run, ck)
    train(cfg, run, seed=5, progress=False, resume=True)
    lines = (run / "metrics.csv").read_text().splitlines()
    assert len(lines) == 4 and lines[1].split(",")[5:7] == ["", ""] and lines[2].split(",")[5] != ""
    assert len(read_scalars(run / EVENT_FILE)["train/score"]) == 3


def test_a_feedback_told_the_breaks_empties_the_buffer_before_them(calibrated):
    """feedback.break_lead_min: the planner's reference. Before each break it aims at break_target,
    so the operator leaves a near-empty buffer that the robot refills while they are away."""
    def at_breaks(lead_min):
        cfg = load_config(REALISTIC, overrides={"feedback": {"buffer_target": 9.0, "buffer_gain": 0.3,
                                                             "break_lead_min": lead_min, "break_target": 0.0}})
        line = Line(cfg, calibrated, np.random.default_rng(4), days=1, trace=True)
        line.run(FeedbackController(cfg, calibrated.table))
        rows = sorted(line.trace, key=lambda r: r.t_end_s)
        starts = [s for s, _ in line.breaks]
        levels = [next((r.buffer_after for r in reversed(rows) if r.t_end_s <= s), 0) for s in starts]
        blocked = sum(r.idle_before_s for r in line.trace if r.station == "robot")
        return np.mean(levels), blocked, line.counters.scrapped

    reactive, told = at_breaks(0.0), at_breaks(20.0)
    assert told[0] < 2.0 < 6.0 < reactive[0]   # the buffer at the breaks' start
    assert told[1] < 0.8 * reactive[1]          # and the robot blocks less while the operator is away
    assert told[2] == reactive[2] == 0


@pytest.mark.ray
def test_tune_feedback_breaks_searches_the_schedule_keys(tmp_path, monkeypatch):
    from twin.experiments import tuning

    monkeypatch.setitem(tuning.GRIDS, "feedback-breaks", {"buffer_target": (9.0,), "break_target": (0.0,),
                                                          "break_lead_min": (0.0, 20.0), "buffer_gain": (0.3,),
                                                          "ct_filter": (0.5,)})
    cfg = load_config(REALISTIC)
    result = tuning.tune_feedback(cfg, tmp_path / "breaks", seeds=1, weeks=1, progress=False,
                                  grid=tuning.GRIDS["feedback-breaks"])
    assert result["points"] == 2
    import csv

    with open(tmp_path / "breaks" / "tuning.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert {float(r["break_lead_min"]) for r in rows} == {0.0, 20.0}
    cheapest = min(rows, key=lambda r: float(r["cost_per_good_product"]))  # the whole cost, labour and output included
    assert result["best"]["break_lead_min"] == float(cheapest["break_lead_min"])
    controller = make_controller(str(tmp_path / "breaks"), cfg, cycle_table(cfg))
    assert controller._fb.break_lead_min == result["best"]["break_lead_min"]


def test_the_shipped_learned_controller_is_its_configs_and_acts_on_the_realistic_day(calibrated):
    """policies/target-dqn was trained with the committed twin/configs/realistic_learner.toml
    (the README's command) and runs under realistic.toml, holding each decision 10 cycles."""
    from twin.config import config_to_dict

    shipped = config_to_dict(load_config("policies/target-dqn/config.toml"))
    committed = config_to_dict(load_config("twin/configs/realistic_learner.toml"))
    # The one difference: it was trained when the always-on power was a flat 60 W, before it became
    # the catalogue's (92 W for the UR5e); that prices the cost reward's energy, not what it observes.
    assert shipped["energy"].pop("standby_w") == 60.0 and committed["energy"].pop("standby_w") == 92.0
    # And it was trained beside the SSM before its parameters were cited (2026-12-25): T_r 0.1 s, a
    # constant 3.3 m/s^2 stop and C = 0, where the config now takes the sensor's and the arm's
    # published figures and C = 128 mm.
    for key, was in (("reaction_time_s", 0.1), ("stop_deceleration_m_s2", 3.3), ("intrusion_m", 0.0)):
        assert shipped["safety"].pop(key) == was
        committed["safety"].pop(key, None)
    assert shipped == committed
    cfg = load_config(REALISTIC)
    policy = make_controller("policies/target-dqn", cfg, calibrated.table)
    assert policy.repeat == 10 and policy.actions.targets == (2.0, 5.0, 9.0)
    line = Line(cfg, calibrated, np.random.default_rng(0), days=1, trace=True)
    line.run(policy)
    robot = [r for r in line.trace if r.station == "robot"]
    assert line.counters.finished > 1400 and line.counters.scrapped == 0
    assert max(r.speed_factor for r in robot) <= calibrated.table.window_edge_sf + 1e-12


def test_the_next_break_observation_counts_down_to_each_break(tmp_path, calibrated):
    cfg = load_config(REALISTIC, overrides={"rl": {"observe_next_break": True}})
    env = GymWorkCell(cfg)
    obs, _ = env.reset(seed=1)
    assert env.observation_space.shape == (11,) and obs[-1] == pytest.approx(2 * 3600)
    mdp = WorkCellMDP(cfg, calibrated, seed=1)
    mdp.reset(0)
    starts = [s for s, _ in mdp.line.breaks]
    done = False
    while not done:
        t = mdp.line.t_robot
        obs, _, done = mdp.step(1)
        seen = mdp.line.observe()
        upcoming = [s for s in starts if s > seen.t]
        assert obs[-1] == pytest.approx((upcoming[0] if upcoming else mdp.line.horizon) - seen.t)
        assert seen.t > t
    # a policy trained on the eleven observations loads and acts; the paper's ten-observation one too
    short = load_config(REALISTIC, overrides={**SHORT, "line": {"shift_hours": 0.25, "break_starts_h": [0.1],
                                                                 "break_minutes": [3.0]},
                                              "rl": {"observe_next_break": True}})
    train(short, tmp_path / "run", seed=0, progress=False)
    plain = load_config(REALISTIC)
    for spec in (str(tmp_path / "run"), "policies/dqn"):
        policy = make_controller(spec, plain, calibrated.table)
        line = Line(plain, calibrated, np.random.default_rng(0), days=1, trace=False)
        line.run(policy)
        assert line.counters.made > 0
    assert make_controller(str(tmp_path / "run"), plain, calibrated.table).names[-1] == "next_break_s"


def test_a_finished_run_logs_its_hyper_parameters_and_its_training_plot(tmp_path):
    """TensorBoard's HPARAMS tab (the session's hyper-parameters and final metrics) and IMAGES
    tab (training.png) from the run's one event file, which still rewrites whole."""
    from tensorboardX.proto.event_pb2 import Event

    run = tmp_path / "run"
    train(load_config(overrides=SHORT), run, seed=1, progress=False)
    buf, i, events = (run / EVENT_FILE).read_bytes(), 0, []
    while i < len(buf):
        (n,) = struct.unpack("<Q", buf[i:i + 8])
        events.append(Event.FromString(buf[i + 12:i + 12 + n]))
        i += 16 + n
    tags = [v.tag for e in events for v in e.summary.value]
    assert "_hparams_/experiment" in tags and "_hparams_/session_start_info" in tags
    images = [v.image for e in events for v in e.summary.value if v.tag == "training"]
    assert len(images) == 1 and images[0].encoded_image_string == (run / "training.png").read_bytes()
    scalars = read_scalars(run / EVENT_FILE)
    assert set(scalars["final/products"][0]) and scalars["final/products"][0][1] > 0
    assert [s for s, _ in scalars["train/score"]] == [0, 1, 2]
