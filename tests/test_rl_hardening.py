"""Hardening of the learning side: sealed files, guarded run folders, checked numbers,
time-limit semantics, atomic writes and progress bars."""

import csv
import dataclasses
import io
import json
import os
import struct
import subprocess
import sys
import textwrap
import unittest
from pathlib import Path

import dm_env
import gymnasium
import numpy as np
import pytest
import torch
from dm_env import test_utils as dm_env_test_utils

import twin.env  # noqa: F401  (registers twin/WorkCell-v0)
import twin.progress
from twin.config import load_config
from twin.errors import TwinError
from twin.experiments import studies
from twin.dqn.checkpoint import canonical_json, load_checkpoint, load_policy_files, save_policy
from twin.env.envs import DmWorkCell, GymWorkCell
from twin.experiments.evaluate import evaluate
from twin.experiments.plots import plt, save_figure
from twin.dqn.policy import load_policy_controller
from twin.experiments.train import METRICS_HEADER, train

from helpers import (one_line_error, policy_weights, read_run_state, resave_policy, run_twin,
                     write_run_state)

SHORT = {"line": {"shift_hours": 0.25}, "dqn": {"episodes": 2, "checkpoint_every": 1, "batch_size": 8,
                                                "target_sync": 20}}
ROOT = Path(__file__).resolve().parent.parent
SHIPPED = sorted(str(p.parent.relative_to(ROOT)) for p in (ROOT / "policies").rglob("policy.json"))


@pytest.fixture(scope="module")
def cfg():
    return load_config(overrides=SHORT)


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory, cfg):
    """A finished 2-episode run (seed 0); tests copy it, never change it."""
    run = tmp_path_factory.mktemp("finished") / "run"
    train(cfg, run, seed=0, progress=False)
    return run


def _copy_run(src, dst):
    dst.mkdir(parents=True)
    for f in src.iterdir():
        (dst / f.name).write_bytes(f.read_bytes())
    return dst


def _snapshot(folder):
    return {f.name: f.read_bytes() for f in sorted(folder.iterdir())}


def _metrics(path):
    return [line.rsplit(",", 1)[0] for line in path.read_text().splitlines()]  # wall_s is wall-clock time


# -- 1. files that lie -------------------------------------------------------------------
def _flip(data: bytes, needle: bytes, offset: int) -> bytes:
    assert data.count(needle) == 1, "the bytes to damage must be found exactly once"
    at = data.index(needle) + offset
    return data[:at] + bytes([data[at] ^ 0x40]) + data[at + 1:]


def _policy_copy(src: Path, dst: Path) -> Path:
    dst.mkdir(parents=True, exist_ok=True)
    for name in ("policy.json", "model.safetensors"):
        (dst / name).write_bytes((src / name).read_bytes())
    return dst


def test_a_flipped_byte_in_a_weight_is_refused(tmp_path, cfg, finished_run):
    from safetensors.numpy import load

    bad = _policy_copy(finished_run, tmp_path / "bad")
    data = (bad / "model.safetensors").read_bytes()
    weight = policy_weights(finished_run)["net.0.weight"]
    damaged = _flip(data, weight.numpy().tobytes(), offset=8 * 7 + 6)  # a high byte of the 8th weight
    (bad / "model.safetensors").write_bytes(damaged)
    # without a check the damage is silent: the file loads and holds another weight
    assert not np.array_equal(load(damaged)["net.0.weight"], weight.numpy())
    with pytest.raises(TwinError, match=r"policy weights .*model\.safetensors do not match the SHA-256 in "
                                        r".*policy\.json: the file is damaged or from another policy"):
        load_policy_controller(bad, cfg)


def test_a_changed_manifest_field_fails_its_seal(tmp_path, cfg, finished_run):
    """An edit that keeps the manifest valid JSON, in the twin's own layout, changes what it
    seals: the sha256 refuses it."""
    bad = _policy_copy(finished_run, tmp_path / "bad")
    manifest = json.loads((bad / "policy.json").read_text())
    manifest["speed_step"] = 0.06
    (bad / "policy.json").write_bytes(canonical_json(manifest))
    with pytest.raises(TwinError, match=r"is damaged or not a twin policy \(its sha256 does not match its fields\)"):
        load_policy_controller(bad, cfg)


def test_a_reformatted_manifest_is_refused(tmp_path, cfg, finished_run):
    bad = _policy_copy(finished_run, tmp_path / "bad")
    manifest = json.loads((bad / "policy.json").read_text())
    (bad / "policy.json").write_text(json.dumps(manifest))  # the same fields, another layout
    with pytest.raises(TwinError, match="its bytes are not the JSON the twin writes"):
        load_policy_controller(bad, cfg)


EVERY_BYTE = [7, pytest.param(1, marks=pytest.mark.slow)]
"""Every 7th byte in the fast suite, every byte in the slow one."""


@pytest.mark.parametrize("step", EVERY_BYTE)
@pytest.mark.parametrize("name", ["policy.json", "model.safetensors"])
def test_every_flipped_byte_of_a_policy_is_refused(tmp_path, finished_run, name, step):
    """Each byte of either file, changed, is refused: the manifest must be its own canonical
    JSON and match its seal, the weights must match the manifest's SHA-256."""
    bad = _policy_copy(finished_run, tmp_path / "bad")
    data = (finished_run / name).read_bytes()
    loaded = []
    for i in range(0, len(data), step):
        damaged = bytearray(data)
        damaged[i] ^= 1 << (i % 8)
        (bad / name).write_bytes(damaged)
        try:
            load_policy_files(bad)
        except TwinError:
            continue
        loaded.append(i)
    assert loaded == []


@pytest.mark.parametrize("step", EVERY_BYTE)
def test_every_flipped_byte_of_a_checkpoint_header_is_refused(tmp_path, cfg, finished_run, step):
    """The header of the checkpoint (its JSON metadata and tensor table) byte by byte, and a
    sample of its tensor bytes: the file must be the twin's own serialisation of what it holds,
    with the SHA-256 of both."""
    run = _copy_run(finished_run, tmp_path / "run")
    data = (finished_run / "checkpoint.safetensors").read_bytes()
    header = 8 + struct.unpack("<Q", data[:8])[0]
    loaded = []
    for i in [*range(0, header, step), *range(header, len(data), 97)]:
        damaged = bytearray(data)
        damaged[i] ^= 1 << (i % 8)
        (run / "checkpoint.safetensors").write_bytes(damaged)
        try:
            load_checkpoint(run / "checkpoint.safetensors")
        except TwinError:
            continue
        loaded.append(i)
    assert loaded == []


def test_a_flipped_byte_in_a_checkpoint_is_refused_on_resume(tmp_path, cfg, finished_run):
    run = _copy_run(finished_run, tmp_path / "run")
    needle = read_run_state(run)["replay"]["rewards"].numpy().tobytes()[:16]
    path = run / "checkpoint.safetensors"
    path.write_bytes(_flip(path.read_bytes(), needle, offset=6))
    with pytest.raises(TwinError, match=r"checkpoint .* is damaged or not a twin checkpoint \(its sha256 does not "
                                        r"match its contents\)"):
        train(cfg, run, seed=0, progress=False, resume=True, episodes=3)


def test_truncated_swapped_and_foreign_files_are_refused(tmp_path, cfg, finished_run):
    from safetensors.numpy import save

    bad = _policy_copy(finished_run, tmp_path / "bad")
    text = (finished_run / "policy.json").read_bytes()
    for cut in (len(text) - 10, len(text) // 2, 100, 0):
        (bad / "policy.json").write_bytes(text[:cut])
        with pytest.raises(TwinError, match="is damaged or not a twin policy"):
            load_policy_controller(bad, cfg)
    (bad / "policy.json").write_bytes(text)
    weights = (finished_run / "model.safetensors").read_bytes()
    for cut in (len(weights) - 10, len(weights) // 2, 8, 0):
        (bad / "model.safetensors").write_bytes(weights[:cut])
        with pytest.raises(TwinError, match="do not match the SHA-256"):
            load_policy_controller(bad, cfg)
    # another policy's weights, or a policy's weights under a layout of another network
    other = train(cfg, tmp_path / "other", seed=1, progress=False).out
    (bad / "model.safetensors").write_bytes((other / "model.safetensors").read_bytes())
    with pytest.raises(TwinError, match="from another policy"):
        load_policy_controller(bad, cfg)
    swapped = resave_policy(finished_run, tmp_path / "swapped", manifest={"obs_names": list(reversed(
        json.loads(text)["obs_names"]))})
    with pytest.raises(TwinError, match="was trained on another observation layout"):
        load_policy_controller(swapped, cfg)
    # files of other tools: a model card's config.json, a checkpoint, a Hugging Face safetensors file
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "policy.json").write_text('{"architectures": ["BertModel"], "hidden_size": 768}\n')
    with pytest.raises(TwinError, match="is not a twin-policy/2 manifest"):
        load_policy_controller(foreign, cfg)
    (foreign / "policy.json").write_bytes((finished_run / "checkpoint.safetensors").read_bytes())
    with pytest.raises(TwinError, match="is damaged or not a twin policy"):
        load_policy_controller(foreign, cfg)
    hf = tmp_path / "hf.safetensors"
    hf.write_bytes(save({"embeddings.weight": np.zeros((4, 4), np.float32)}, metadata={"format": "pt"}))
    with pytest.raises(TwinError, match="is not a twin-checkpoint/2 file"):
        load_checkpoint(hf)
    (foreign / "policy.json").write_bytes(pickle_bytes := __import__("pickle").dumps({"kind": "twin-dqn-policy/1"}))
    assert pickle_bytes
    with pytest.raises(TwinError, match="not JSON"):
        load_policy_controller(foreign, cfg)


def test_a_folder_of_the_earlier_torch_format_is_refused_with_the_conversion(tmp_path, cfg, finished_run):
    legacy = tmp_path / "legacy"
    legacy.mkdir()
    (legacy / "policy.pt").write_bytes(b"PK\x03\x04 whatever it holds")
    with pytest.raises(TwinError, match=rf"policy folder {legacy} holds a policy.pt of the earlier torch format "
                                        rf"and no policy.json; convert it once with `twin convert {legacy}`"):
        load_policy_controller(legacy, cfg)


def test_the_cli_reports_a_damaged_policy_in_one_line(tmp_path, finished_run):
    bad = _policy_copy(finished_run, tmp_path / "bad")
    weight = policy_weights(finished_run)["net.2.bias"]
    (bad / "model.safetensors").write_bytes(_flip((bad / "model.safetensors").read_bytes(),
                                                  weight.numpy().tobytes(), offset=7))
    proc = run_twin("simulate", "--policy", str(bad), "--json")
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr.startswith("twin: error: ") and proc.stderr.count("\n") == 1
    assert "do not match the SHA-256" in proc.stderr


@pytest.mark.parametrize("path", SHIPPED)
def test_every_shipped_policy_is_sealed_and_loads(path):
    manifest, tensors, _ = load_policy_files(ROOT / path)
    assert manifest["sha256"] and manifest["weights_sha256"]
    assert not (ROOT / path / "policy.pt").exists()
    if manifest["algo"] == "dqn":
        load_policy_controller(ROOT / path, load_config())
    else:  # a library learner's policy, rebuilt as a torch MLP (twin/dqn/mlp.py)
        from twin.dqn.mlp import load_mlp_policy

        assert manifest["algo"] in ("sb3-ppo", "sb3-qrdqn", "sb3-dqn", "sb3-a2c")
        load_mlp_policy(ROOT / path, load_config(ROOT / path / "config.toml"))


# -- 1b. sealed files that lie: every field is checked ----------------------------------------------
def _weights(change):
    """A lie told by the tensors: ``change`` edits a copy of them."""
    def lie(manifest, tensors):
        change(tensors)
    return lie


def _manifest(**fields):
    """A lie told by the manifest: these fields (None removes one)."""
    def lie(manifest, tensors):
        for k, v in fields.items():
            if v is None:
                manifest.pop(k)
            else:
                manifest[k] = v
    return lie


def _nan_weight(t):
    t["net.0.weight"] = t["net.0.weight"].clone()
    t["net.0.weight"][1, 2] = float("nan")


def _inf_high(t):
    t["norm_high"] = t["norm_high"].clone()
    t["norm_high"][0] = float("inf")


POLICY_LIES = [
    (_manifest(hidden=["x"]), r"field hidden\[0\] must be an integer in 1 \.\. 4096, got 'x'"),
    (_manifest(hidden=[5, 5]), (r"field state_dict does not match its declared network \[5, 5\] "
                                r"\(net\.2\.weight is \[3, 5\], expected \[5, 5\], net\.2\.bias is \[3\], "
                                r"expected \[5\], net\.4\.weight missing\)")),
    (_manifest(hidden=[10**9]), r"field hidden\[0\] must be an integer in 1 \.\. 4096, got 1000000000"),
    (_manifest(hidden=5), r"field hidden must be a list, got 5"),
    (_manifest(speed_step="nan"), r"field speed_step must be a finite number in \(0, 2\.5\], got 'nan'"),
    (_manifest(speed_step="abc"), r"field speed_step must be a finite number in \(0, 2\.5\], got 'abc'"),
    (_manifest(speed_step=-0.05), r"field speed_step must be a finite number in \(0, 2\.5\], got -0\.05"),
    (_manifest(speed_step=1e300), r"field speed_step must be a finite number in \(0, 2\.5\], got 1e\+300"),
    (_manifest(speed_step=True), r"field speed_step must be a finite number"),
    (_manifest(speed_step=None), r"field speed_step is missing"),
    (_manifest(algo="ppo"), r"field algo must be 'dqn' \(the twin's DQN\), got 'ppo'"),
    (_manifest(normalization="zscore"), r"field normalization must be 'minmax', got 'zscore'"),
    (_manifest(config_toml=3), r"field config_toml must be a string, got 3"),
    (_weights(lambda t: t.update(norm_low=t["norm_low"][:3])),
     r"field norm_low must be a float64 tensor of shape \[10\], got a float64 tensor of shape \[3\]"),
    (_weights(lambda t: t.update(norm_high=t["norm_high"].float())), r"field norm_high must be a float64 tensor"),
    (_weights(lambda t: t.update(norm_low=t["norm_high"] + 1.0)), r"field norm_low must not exceed norm_high, but "
                                                                   r"does for"),
    (_weights(lambda t: t.pop("norm_low")), r"field norm_low is missing"),
    (_weights(_inf_high), r"field norm_high must be finite"),
    (_weights(_nan_weight), r"field state_dict\['net\.0\.weight'\] must be finite, but holds 1 NaN or infinite "
                            r"values"),
    (_weights(lambda t: t.update({"net.0.weight": t["net.0.weight"].float()})),
     r"field state_dict\['net\.0\.weight'\] must be a float64 tensor of shape \[5, 10\]"),
    (_weights(lambda t: t.pop("net.2.bias")), r"field state_dict does not match .*\(net\.2\.bias missing\)"),
    (_weights(lambda t: t.update({"net.9.bias": torch.zeros(1, dtype=torch.float64)})),
     r"field state_dict does not match .*\(net\.9\.bias unexpected\)"),
    (_weights(lambda t: t.update(extra=torch.zeros(1, dtype=torch.float64))),
     r"field tensors must hold only the network and norm_low, norm_high; extra unexpected"),
]


@pytest.mark.parametrize("lie, match", POLICY_LIES)
def test_a_sealed_policy_with_a_bad_field_is_refused_naming_it(tmp_path, cfg, finished_run, lie, match):
    manifest, tensors, _ = load_policy_files(finished_run)
    manifest = {k: v for k, v in manifest.items() if k not in ("format", "tensors", "weights_file",
                                                                "weights_sha256", "sha256")}
    lie(manifest, tensors)
    save_policy(tmp_path, manifest, tensors)  # valid checksums: anyone can recompute them
    with pytest.raises(TwinError, match=f"^policy {tmp_path / 'policy.json'}: {match}") as err:
        load_policy_controller(tmp_path, cfg)
    assert str(err.value).endswith("; retrain it") and "\n" not in str(err.value)


def test_equal_normaliser_bounds_are_accepted_and_map_to_zero(tmp_path, cfg, finished_run):
    high = policy_weights(finished_run)["norm_high"]
    resave_policy(finished_run, tmp_path, tensors={"norm_low": high.clone()})
    ctl = load_policy_controller(tmp_path, cfg)
    x = high.numpy()
    assert np.all(ctl.norm(x) == 0.0)  # MinMaxNormalizer: a zero span divides by 1, the value seen maps to 0
    assert np.all(np.isin(ctl.norm(np.stack([x - 5.0, x + 5.0])), (0.0, 1.0)))  # and others clip, finite


def test_the_cli_reports_a_lying_policy_and_a_pickle_in_one_line(tmp_path, finished_run):
    """In a fresh interpreter with every warning shown: one line each, and nothing unpickled."""
    import pickle

    resave_policy(finished_run, tmp_path / "lying", manifest={"speed_step": "nan"})
    (tmp_path / "pickled").mkdir()
    (tmp_path / "pickled" / "policy.json").write_bytes(pickle.dumps({"kind": "twin-dqn-policy/1"}, protocol=4))
    (tmp_path / "legacy").mkdir()
    torch.save({"kind": "twin-dqn-policy/1"}, tmp_path / "legacy" / "policy.pt")
    cases = ((tmp_path / "lying", "field speed_step must be a finite number in (0, 2.5], got 'nan'"),
             (tmp_path / "pickled", "is damaged or not a twin policy (not JSON"),
             (tmp_path / "legacy", "earlier torch format"))
    driver = textwrap.dedent("""
        import contextlib, io, json, sys
        from twin.cli import main
        for folder in sys.argv[1:]:
            out, err = io.StringIO(), io.StringIO()
            with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
                rc = main(["simulate", "--policy", folder, "--json"])
            print(json.dumps([rc, out.getvalue(), err.getvalue()]))
        """)
    proc = subprocess.run([sys.executable, "-c", driver, *(str(f) for f, _ in cases)], capture_output=True,
                          text=True, env={**os.environ, "PYTHONWARNINGS": "default"})
    assert proc.stderr == "", proc.stderr  # no warning of torch, pickle or anyone
    for (folder, match), line in zip(cases, proc.stdout.splitlines(), strict=True):
        rc, out, err = json.loads(line)
        assert rc == 2 and out == "", err
        assert err.startswith("twin: error: ") and err.count("\n") == 1, err
        assert match in err


def _bad_rng(ck):
    ck["rng"] = {**ck["rng"], "state": {"state": "x", "inc": 1}}


def _short_replay(ck):
    ck["replay"]["obs"] = ck["replay"]["obs"][:-1]


def _bad_action(ck):
    ck["replay"]["actions"][0] = 7


def _negative_moment(ck):
    ck["agent"]["adam_v"][0][0, 0] = -1.0


def _nan_target(ck):
    ck["agent"]["target"]["net.2.bias"][0] = float("nan")


def _row_without_loss(ck):
    ck["metrics"][1].pop("loss")


def _nan_score(ck):
    ck["metrics"][0]["score"] = "nan"


CHECKPOINT_LIES = [
    (lambda c: c.update(episode=-5), r"field episode must be an integer in 0 \.\. 2, got -5"),
    (lambda c: c.update(episode=3), r"field episode must be an integer in 0 \.\. 2, got 3"),
    (lambda c: c.update(episode="2"), r"field episode must be an integer in 0 \.\. 2, got '2'"),
    (lambda c: c.update(episode=1), r"field metrics must hold one row per episode done \(1\), holds 2"),
    (lambda c: c.pop("metrics"), r"field metrics is missing"),
    (_row_without_loss, r"field metrics\[1\] must hold exactly the keys episode, .*; loss missing"),
    (_nan_score, r"field metrics\[0\]\.score must be a finite number"),
    (lambda c: c.update(config_toml="[dqn\nlr = "), r"field config_toml is not valid TOML \("),
    (lambda c: c.update(config_toml=c["config_toml"].replace("lr = 0.0025", "lr = -1.0")),
     r"field config_toml does not load as a config \(.*dqn\.lr"),
    (_bad_rng, r"field rng is not a numpy PCG64 generator state \("),
    (lambda c: c.update(rng=5), r"field rng is not a numpy PCG64 generator state"),
    (lambda c: c.update(torch_rng=c["torch_rng"][:10]), r"field torch_rng must be a uint8 tensor of shape"),
    (_short_replay, r"field replay\.obs must be a float64 tensor of shape \[\d+, 10\]"),
    (lambda c: c["replay"].update(size=c["replay"]["size"] + 1), r"field replay\.obs must be a float64 tensor"),
    (lambda c: c["replay"].update(pos=0), r"field replay\.pos must be an integer in \d+ \.\. \d+, got 0"),
    (_bad_action, r"field replay\.actions must be actions in 0 \.\. 2"),
    (lambda c: c["replay"].pop("rewards"), r"field replay must hold exactly the keys .*; rewards missing"),
    (_negative_moment, r"field agent\.adam_v\[0\] must not be negative"),
    (_nan_target, r"field agent\.target\['net\.2\.bias'\] must be finite"),
    (lambda c: c["agent"].update(train_steps=-1), r"field agent\.train_steps must be an integer of at least 0"),
    (lambda c: c["norm"].update(low=c["norm"]["high"] + 1), r"field norm\.low must not exceed norm\.high"),
    (lambda c: c.update(seed=2**40), r"field seed must be an integer in 0 \.\. 4294967295"),
]


@pytest.mark.parametrize("lie, match", CHECKPOINT_LIES)
def test_a_sealed_checkpoint_with_a_bad_field_is_refused_on_resume(tmp_path, cfg, finished_run, lie, match):
    run = _copy_run(finished_run, tmp_path / "run")
    ck = read_run_state(run)
    lie(ck)
    write_run_state(run, ck)
    before = _snapshot(run)
    with pytest.raises(TwinError, match=f"^checkpoint {run / 'checkpoint.safetensors'}: {match}") as err:
        train(cfg, run, seed=0, progress=False, resume=True, episodes=3)
    assert "\n" not in str(err.value) and str(err.value).endswith("start the run afresh with --force")
    assert _snapshot(run) == before


def test_the_cli_reports_a_lying_checkpoint_in_one_line(tmp_path, finished_run):
    run = _copy_run(finished_run, tmp_path / "run")
    ck = read_run_state(run)
    ck["episode"] = -5
    write_run_state(run, ck)
    proc = run_twin("train", "--resume", "--out", run, "--config", run / "config.toml", "--episodes", 3)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1, proc.stderr
    assert proc.stderr.startswith("twin: error: checkpoint ") and "field episode must be an integer" in proc.stderr


def test_an_earlier_format_run_converts_to_the_same_weights_and_resumes(tmp_path, cfg, finished_run):
    """`twin convert` carries a sealed policy.pt and checkpoint.pt of the earlier format over
    tensor for tensor, and the run then resumes; an unsealed or tampered file is not converted."""
    from twin.experiments.convert import legacy_digest

    legacy = _copy_run(finished_run, tmp_path / "legacy")
    manifest, tensors, _ = load_policy_files(legacy)
    old_policy = {"kind": "twin-dqn-policy/1", **{k: v for k, v in manifest.items() if k not in (
        "format", "tensors", "weights_file", "weights_sha256", "sha256", "algo", "normalization")},
        "state_dict": {k: v for k, v in tensors.items() if k.startswith("net.")},
        "norm_low": tensors["norm_low"], "norm_high": tensors["norm_high"]}
    old_policy["sha256"] = legacy_digest(old_policy)
    state = read_run_state(legacy)
    state["replay"] = {k: (torch.as_tensor(v) if isinstance(v, np.ndarray) else v) for k, v in state["replay"].items()}
    old_ck = {"kind": "twin-dqn-checkpoint/1", **state}
    old_ck["audits"] = {}
    old_ck["sha256"] = legacy_digest(old_ck)
    for name in ("policy.json", "model.safetensors", "checkpoint.safetensors"):
        (legacy / name).unlink()
    torch.save(old_policy, legacy / "policy.pt")
    torch.save(old_ck, legacy / "checkpoint.pt")
    proc = run_twin("convert", legacy)
    assert proc.returncode == 0 and "converted policy.pt, checkpoint.pt" in proc.stdout, proc.stderr
    back = policy_weights(legacy)
    assert set(back) == set(tensors) and all(torch.equal(back[k], tensors[k]) for k in tensors)
    assert not (legacy / "policy.pt").exists() and not (legacy / "checkpoint.pt").exists()
    train(cfg, legacy, seed=0, progress=False, resume=True, episodes=3)
    tampered = tmp_path / "tampered"
    tampered.mkdir()
    old_policy["speed_step"] = 0.5
    torch.save(old_policy, tampered / "policy.pt")
    one_line_error(run_twin("convert", tampered), "seal is missing or does not match its contents")
    assert (tampered / "policy.pt").exists() and not (tampered / "policy.json").exists()


# -- 2. the run folder ---------------------------------------------------------------------
@pytest.mark.parametrize("holds", ["run", "policy.json", "model.safetensors", "checkpoint.safetensors",
                                   "metrics.csv", "policy.pt", "checkpoint.pt"])
def test_a_folder_holding_a_run_or_policy_is_refused(tmp_path, cfg, finished_run, holds):
    out = tmp_path / "out"
    if holds == "run":
        _copy_run(finished_run, out)
    else:
        out.mkdir()
        source = finished_run / holds
        (out / holds).write_bytes(source.read_bytes() if source.exists() else b"an earlier torch file")
    before = _snapshot(out)
    with pytest.raises(TwinError, match=r"already holds a training run .*--force to replace it") as err:
        train(cfg, out, seed=1, progress=False)
    assert ("--resume" in str(err.value)) == (holds in ("run", "checkpoint.safetensors"))
    assert _snapshot(out) == before


def test_force_starts_afresh_and_deletes_only_the_runs_files(tmp_path, cfg, finished_run):
    out = _copy_run(finished_run, tmp_path / "out")
    (out / "notes.txt").write_text("mine")
    (out / "eval").mkdir()
    train(cfg, out, seed=1, progress=False, force=True, stop_after=1, episodes=3)
    names = {f.name for f in out.iterdir()}
    assert names == {"notes.txt", "eval", "checkpoint.safetensors", "metrics.csv", "run.json", "config.toml",
                     "events.out.tfevents.twin"}
    assert json.loads((out / "run.json").read_text())["seed"] == 1
    assert len(_metrics(out / "metrics.csv")) == 2  # header + the new run's one episode
    with pytest.raises(TwinError, match="give one of them"):
        train(cfg, out, seed=1, progress=False, force=True, resume=True)


def test_a_second_run_into_a_locked_folder_names_the_holders_pid(tmp_path, cfg):
    out = tmp_path / "out"
    out.mkdir()
    holder = subprocess.Popen([sys.executable, "-c", textwrap.dedent("""
        import fcntl, os, sys, time
        fd = os.open(sys.argv[1], os.O_RDWR | os.O_CREAT)
        fcntl.flock(fd, fcntl.LOCK_EX)
        os.write(fd, str(os.getpid()).encode())
        print("locked", flush=True)
        time.sleep(60)
        """), str(out / ".lock")], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        with pytest.raises(TwinError, match=rf"in use by another training run \(PID {holder.pid}\)"):
            train(cfg, out, seed=0, progress=False)
    finally:
        holder.kill()
        holder.wait()
    assert {f.name for f in out.iterdir()} == {".lock"}  # nothing written; the lock file is the holder's


@pytest.mark.slow
def test_two_runs_started_into_one_folder_do_not_interleave(tmp_path):
    out = tmp_path / "out"
    script = textwrap.dedent(f"""
        import sys
        from twin.config import load_config
        from twin.errors import TwinError
        from twin.experiments.train import train
        cfg = load_config(overrides={dict(SHORT, dqn={**SHORT['dqn'], 'episodes': 6})!r})
        try:
            train(cfg, {str(out)!r}, seed=int(sys.argv[1]), progress=False)
        except TwinError as exc:
            print(exc, file=sys.stderr)
            sys.exit(2)
        """)
    procs = [subprocess.Popen([sys.executable, "-c", script, str(seed)], stderr=subprocess.PIPE, text=True)
             for seed in (0, 1)]
    results = [(p.wait(), p.stderr.read()) for p in procs]
    assert sorted(rc for rc, _ in results) == [0, 2], results
    refused = next(err for rc, err in results if rc == 2)
    assert "in use by another training run" in refused or "already holds a training run" in refused
    seed = json.loads((out / "run.json").read_text())["seed"]
    assert read_run_state(out)["seed"] == seed
    assert not (out / ".lock").exists()


def test_unusable_out_paths_are_refused_before_any_work(tmp_path, cfg):
    (tmp_path / "file").write_text("x")
    with pytest.raises(TwinError, match="is an existing file; give a folder"):
        train(cfg, tmp_path / "file", progress=False)
    with pytest.raises(TwinError, match="does not exist|is not a folder"):
        train(cfg, tmp_path / "file" / "run", progress=False)
    if os.geteuid() != 0:
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o555)
        try:
            with pytest.raises(TwinError, match="is not writable"):
                train(cfg, ro / "run", progress=False)
        finally:
            ro.chmod(0o755)


@pytest.mark.parametrize("kwargs, match", [
    ({"seed": -1}, "--seed must be an integer in 0 .. 4294967295, got -1"),
    ({"seed": 2**32}, "--seed must be an integer in 0 .. 4294967295"),
    ({"seed": 1.5}, "--seed must be an integer"),
    ({"seed": True}, "--seed must be an integer"),
    ({"episodes": 0}, "--episodes must be an integer of at least 1, got 0"),
    ({"episodes": -2}, "--episodes must be an integer of at least 1, got -2"),
    ({"backend_name": "fast"}, "unknown backend 'fast'"),
    ({"resume": True}, "nothing to resume"),
])
def test_bad_arguments_leave_no_out_folder(tmp_path, cfg, kwargs, match):
    out = tmp_path / "new" / "run"
    with pytest.raises(TwinError, match=match):
        train(cfg, out, progress=False, **kwargs)
    assert not (tmp_path / "new").exists()


def test_a_batch_larger_than_the_replay_memory_is_refused(tmp_path, cfg):
    big = dataclasses.replace(cfg, dqn=dataclasses.replace(cfg.dqn, batch_size=64, replay_size=32))
    with pytest.raises(TwinError, match=r"dqn.batch_size \(64\) is larger than dqn.replay_size \(32\)"):
        train(big, tmp_path / "run", progress=False)
    assert not (tmp_path / "run").exists()


def test_a_failed_run_leaves_no_lock_and_no_temporary_files(tmp_path, cfg, finished_run):
    run = _copy_run(finished_run, tmp_path / "run")
    before = _snapshot(run)
    with pytest.raises(TwinError):
        train(cfg, run, seed=5, progress=False, resume=True, episodes=3)
    assert _snapshot(run) == before
    train(cfg, run, seed=0, progress=False, resume=True, episodes=3)
    assert not [f.name for f in run.iterdir() if f.name.startswith(".")]


# -- 3. resuming -----------------------------------------------------------------------------
def _with(cfg, section, **values):
    return dataclasses.replace(cfg, **{section: dataclasses.replace(getattr(cfg, section), **values)})


@pytest.mark.parametrize("change, match", [
    (lambda c: _with(c, "dqn", lr=0.001),
     r"trained with dqn.lr = 0.0025, the config says 0.001; resume with the same config or start a new --out$"),
    (lambda c: _with(c, "rl", reward="scaled"), r'trained with rl.reward = "penalty", the config says "scaled";'),
    (lambda c: _with(c, "dqn", hidden=(7,)), r"trained with dqn.hidden = \[5\], the config says \[7\];"),
    (lambda c: dataclasses.replace(c, operators=(dataclasses.replace(c.operators[0], base_ct_s=41.0),
                                                 *c.operators[1:])),
     r"trained with operators\[0\].base_ct_s = 40.0, the config says 41.0;"),
    (lambda c: _with(_with(c, "dqn", gamma=0.9, target_sync=7), "line", buffer_capacity=5),
     r"trained with line.buffer_capacity = 10, the config says 5 \(and 2 more keys: dqn.gamma, dqn.target_sync\)"),
])
def test_resume_names_the_key_that_differs(tmp_path, cfg, finished_run, change, match):
    run = _copy_run(finished_run, tmp_path / "run")
    with pytest.raises(TwinError, match=match):
        train(change(cfg), run, seed=0, progress=False, resume=True, episodes=3)


def test_resume_names_a_different_seed_or_backend(tmp_path, cfg, finished_run):
    run = _copy_run(finished_run, tmp_path / "run")
    with pytest.raises(TwinError, match="trained with seed 0, this run's seed is 4; resume with --seed 0"):
        train(cfg, run, seed=4, progress=False, resume=True, episodes=3)
    with pytest.raises(TwinError, match="trained with backend calibrated, this run's is physics; resume with "
                                        "--backend calibrated"):
        train(cfg, run, backend_name="physics", progress=False, resume=True, episodes=3)


def test_a_finished_run_extends_to_more_episodes_as_if_never_stopped(tmp_path, cfg, finished_run):
    run = _copy_run(finished_run, tmp_path / "run")
    train(dataclasses.replace(cfg, dqn=dataclasses.replace(cfg.dqn, episodes=4)), run, seed=0, progress=False,
          resume=True)  # as `twin train --resume --episodes 4` passes it, through the config
    whole = tmp_path / "whole"
    train(cfg, whole, seed=0, progress=False, episodes=4)
    assert _metrics(run / "metrics.csv") == _metrics(whole / "metrics.csv")
    a, b = policy_weights(run), policy_weights(whole)
    assert set(a) == set(b) and all(torch.equal(a[k], b[k]) for k in a)
    assert json.loads((run / "run.json").read_text())["episodes"] == 4
    assert load_config(run / "config.toml").dqn.episodes == 4


def test_an_interrupted_run_resumes_to_its_planned_episodes(tmp_path, cfg):
    run = tmp_path / "run"
    train(cfg, run, seed=0, progress=False, episodes=3, stop_after=1)
    train(cfg, run, seed=0, progress=False, resume=True)  # cfg.dqn.episodes is 2: not a reason to stop early
    assert len(_metrics(run / "metrics.csv")) == 1 + 3 and (run / "policy.json").is_file()
    short = tmp_path / "short"
    train(cfg, short, seed=0, progress=False, episodes=3, stop_after=1)
    train(cfg, short, seed=0, progress=False, resume=True, episodes=2)  # asked for explicitly
    assert _metrics(short / "metrics.csv") == _metrics(run / "metrics.csv")[:3]
    assert json.loads((short / "run.json").read_text())["episodes"] == 2


def test_resuming_a_finished_run_without_more_episodes_is_a_clear_error(tmp_path, cfg, finished_run):
    run = _copy_run(finished_run, tmp_path / "run")
    before = _snapshot(run)
    with pytest.raises(TwinError, match=r"is finished \(2 episodes\); resume with --episodes N, N > 2, to extend"):
        train(cfg, run, seed=0, progress=False, resume=True)
    with pytest.raises(TwinError, match="has 2 episodes done, more than the 1 asked for"):
        train(cfg, run, seed=0, progress=False, resume=True, episodes=1)
    assert _snapshot(run) == before


# -- 4. numbers in evaluate and the studies ----------------------------------------------------
@pytest.mark.parametrize("kwargs, match", [
    ({"seed": -3}, "--seed must be an integer in 0 .. 4294967295"),
    ({"weeks": 0}, "--weeks must be an integer of at least 1"),
    ({"target_per_hour": 0}, "--target-per-hour must be a finite number of products per hour above 0, got 0"),
    ({"target_per_hour": -72.0}, "--target-per-hour must be"),
    ({"target_per_hour": float("nan")}, "--target-per-hour must be"),
    ({"target_per_hour": float("inf")}, "--target-per-hour must be"),
])
def test_evaluate_refuses_bad_numbers(calibrated, kwargs, match):
    with pytest.raises(TwinError, match=match):
        evaluate(load_config(), calibrated, ["static"], progress=False, **{"weeks": 1, **kwargs})


def test_evaluate_takes_an_explicit_demand(calibrated):
    cfg = load_config(overrides={"line": {"shift_hours": 0.5}})
    out = evaluate(cfg, calibrated, ["static"], weeks=1, target_per_hour=60.0, progress=False)
    assert out["target_per_hour"] == 60.0
    assert evaluate(cfg, calibrated, ["static"], weeks=1, progress=False)["target_per_hour"] == 72.0


@pytest.mark.parametrize("kwargs, match", [
    ({"episodes": 0}, "--episodes must be an integer of at least 1, got 0"),
    ({"episodes": -2}, "--episodes must be an integer of at least 1, got -2"),
    ({"episodes": 1, "seed": 2**32}, "--seed must be an integer in 0 .. 4294967295"),
])
def test_gamma_reward_refuses_bad_numbers(tmp_path, kwargs, match):
    cfg = load_config(overrides={**SHORT, "dqn": {**SHORT["dqn"], "episodes": 1}})
    with pytest.raises(TwinError, match=match):
        studies.gamma_reward(cfg, tmp_path / "gr", progress=False, **kwargs)
    assert not (tmp_path / "gr").exists()


def test_gamma_reward_refuses_a_folder_of_earlier_runs_before_training(tmp_path, finished_run):
    cfg = load_config(overrides=SHORT)
    _copy_run(finished_run, tmp_path / "gr" / "scaled_gamma0.9")
    with pytest.raises(TwinError, match="scaled_gamma0.9 already holds a training run"):
        studies.gamma_reward(cfg, tmp_path / "gr", episodes=1, progress=False)
    assert {f.name for f in (tmp_path / "gr").iterdir()} == {"scaled_gamma0.9"}


def test_gamma_reward_advice_names_force_not_resume(tmp_path, finished_run):
    cfg = load_config(overrides=SHORT)
    _copy_run(finished_run, tmp_path / "gr" / "penalty_gamma0.1")  # holds a checkpoint
    with pytest.raises(TwinError, match=r"penalty_gamma0.1 already holds a training run .*; pass --force to replace "
                                        r"it, or choose another --out") as err:
        studies.gamma_reward(cfg, tmp_path / "gr", episodes=1, progress=False)
    assert "--resume" not in str(err.value)


@pytest.mark.parametrize("name", ["gamma_reward.csv", "fig8_gamma_reward.png"])
def test_gamma_reward_refuses_a_folder_of_an_earlier_study(tmp_path, name):
    cfg = load_config(overrides={**SHORT, "dqn": {**SHORT["dqn"], "episodes": 1}})
    (tmp_path / "gr").mkdir()
    (tmp_path / "gr" / name).write_text("earlier")
    with pytest.raises(TwinError, match=f"--out {tmp_path / 'gr'} already holds a gamma-reward study \\({name}\\); "
                                        "pass --force to replace it, or choose another --out"):
        studies.gamma_reward(cfg, tmp_path / "gr", progress=False)
    assert [f.name for f in (tmp_path / "gr").iterdir()] == [name]


@pytest.mark.ray
def test_a_second_grid_into_one_folder_is_refused_unless_forced(tmp_path, calibrated, monkeypatch):
    monkeypatch.setattr(studies, "GRID_NODES", studies.GRID_NODES[:1])  # 2 x 1 x 3 networks: the refusal is the point
    out = tmp_path / "grid"
    studies.grid(load_config(), calibrated, out, steps=1, sizes=(40,), progress=False)
    before = _snapshot(out)
    with pytest.raises(TwinError, match=r"already holds a grid study \(grid.csv, fig5_grid.png\); pass --force to "
                                        "replace it, or choose another --out"):
        studies.grid(load_config(), calibrated, out, steps=2, sizes=(40,), progress=False)
    assert _snapshot(out) == before
    (out / "grid.csv").unlink()
    with pytest.raises(TwinError, match=r"already holds a grid study \(fig5_grid.png\)"):
        studies.grid(load_config(), calibrated, out, steps=2, sizes=(40,), progress=False)
    studies.grid(load_config(), calibrated, out, steps=2, sizes=(40,), progress=False, force=True)
    assert len((out / "grid.csv").read_text().splitlines()) == 1 + 2 * 1 * 3


@pytest.mark.parametrize("kwargs, match", [
    ({"sizes": (0,)}, r"--sizes must be integers of at least 36 .*dqn.batch_size = 32 minibatch\), got 0"),
    ({"sizes": (35,)}, "--sizes must be integers of at least 36"),
    ({"sizes": ()}, "--sizes needs at least one dataset size"),
    ({"steps": 0}, "--steps must be an integer of at least 1, got 0"),
    ({"seed": -1}, "--seed must be an integer"),
])
def test_grid_refuses_bad_numbers(tmp_path, calibrated, kwargs, match):
    with pytest.raises(TwinError, match=match):
        studies.grid(load_config(), calibrated, tmp_path / "grid", progress=False, **{"sizes": (40,), **kwargs})
    assert not (tmp_path / "grid").exists()


# -- 5. the end of a day is a time limit ---------------------------------------------------------
def test_gymnasium_truncates_at_the_end_of_a_day_and_refuses_to_step_past_it(cfg):
    env = GymWorkCell(cfg)
    with pytest.raises(RuntimeError, match=r"call reset\(\)"):
        env.step(1)
    env.reset(seed=2)
    flags = []
    truncated = False
    while not truncated:
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        flags.append((terminated, truncated))
    assert len(flags) > 20 and flags[-1] == (False, True) and set(flags[:-1]) == {(False, False)}
    with pytest.raises(TwinError, match=r"the day has ended .*call reset\(\)"):
        env.step(1)
    env.reset()
    env.step(1)
    genv = gymnasium.make("twin/Default-v1", config=cfg)
    genv.reset(seed=0)
    while not genv.step(1)[3]:
        pass
    with pytest.raises(RuntimeError, match=r"reset\(\)"):
        genv.step(1)


def test_environments_refuse_a_bad_seed(cfg):
    with pytest.raises(TwinError, match="seed must be an integer in 0 .. 4294967295, got -1"):
        GymWorkCell(cfg).reset(seed=-1)
    with pytest.raises(TwinError, match="seed must be an integer in 0 .. 4294967295"):
        DmWorkCell(cfg, seed=2**32)


def test_dm_env_ends_a_day_with_a_truncation_of_discount_one(cfg):
    env = DmWorkCell(cfg, seed=1)
    ts = env.reset()
    discounts = []
    while not ts.last():
        ts = env.step(2)
        discounts.append(ts.discount)
    assert ts.step_type == dm_env.StepType.LAST and ts.discount == 1.0 and set(discounts) == {1.0}
    nxt = env.step(0)  # dm_env's contract: a step after LAST starts the next episode
    assert nxt.first()


class DmEnvContractTest(dm_env_test_utils.EnvironmentTestMixin, unittest.TestCase):
    """dm_env's own conformance checks (a fresh env's and a finished episode's step() restart)."""

    def make_object_under_test(self):
        return DmWorkCell(load_config(overrides={"line": {"shift_hours": 0.1}}), seed=0)

    def make_action_sequence(self):
        return [1] * 120  # more than a day's decisions


def test_our_training_loop_still_bootstraps_at_the_end_of_a_day(tmp_path):
    """The shipped policy's first episodes reproduce (the README's training command)."""
    out = tmp_path / "run"
    train(load_config(ROOT / "policies/dqn/config.toml"), out, seed=0, progress=False, episodes=2)
    with open(out / "metrics.csv", encoding="utf-8") as f:
        ours = list(csv.DictReader(f))
    with open(ROOT / "policies/dqn/metrics.csv", encoding="utf-8") as f:
        shipped = list(csv.DictReader(f))[:2]
    # the shipped run predates the energy_kwh and defects columns; every column it has agrees:
    # episode and products exactly; score, idle, epsilon and loss to 1e-9 (the cycle
    # table's durations are sums of 2.5 ms steps, the shipped run's of 2 ms steps,
    # which rounds differently: idle moved by 8 ns in a day)
    assert list(ours[0]) == list(METRICS_HEADER) and set(shipped[0]) == set(METRICS_HEADER) - {"energy_kwh", "defects"}
    for a, b in zip(ours, shipped):
        assert (a["episode"], a["products"]) == (b["episode"], b["products"])
        for k in ("score", "robot_idle_s", "human_idle_s", "epsilon", "loss"):
            assert float(a[k]) == pytest.approx(float(b[k]), rel=1e-9, abs=1e-6), k
        assert float(a["energy_kwh"]) > 0 and a["defects"] == "0"


# -- 6. atomic writes ------------------------------------------------------------------------------
def test_a_failed_save_leaves_the_old_files_and_no_temporary_file(tmp_path, monkeypatch, finished_run):
    import twin.dqn.checkpoint as store

    folder = _policy_copy(finished_run, tmp_path / "policy")
    run = _copy_run(finished_run, tmp_path / "run")
    before, ck_before = _snapshot(folder), _snapshot(run)
    manifest, tensors, _ = load_policy_files(folder)
    state = read_run_state(run)
    original = store.write_bytes_atomic

    def broken_write(path, write):
        def half(f):
            f.write(b"half a file")
            raise KeyboardInterrupt
        original(path, half)

    monkeypatch.setattr(store, "write_bytes_atomic", broken_write)
    with pytest.raises(KeyboardInterrupt):
        save_policy(folder, manifest, tensors)
    with pytest.raises(KeyboardInterrupt):
        write_run_state(run, state)
    assert _snapshot(folder) == before and _snapshot(run) == ck_before


def test_a_failed_figure_leaves_no_temporary_file(tmp_path):
    fig, _ = plt.subplots()

    def broken(path, **kwargs):
        Path(path).write_bytes(b"partial")
        raise OSError("disk full")

    fig.savefig = broken
    with pytest.raises(TwinError, match="disk full"):  # twin.io turns a failed write into one line
        save_figure(fig, tmp_path / "fig.png")
    assert list(tmp_path.iterdir()) == [] and not plt.fignum_exists(fig.number)


# -- 7. progress bars ------------------------------------------------------------------------------
class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def _stderr_of(monkeypatch, fn, enabled=True) -> str:
    term = _Terminal()
    monkeypatch.setattr(sys, "stderr", term)
    twin.progress.set_enabled(enabled)
    try:
        fn()
    finally:
        twin.progress.set_enabled(True)
    return term.getvalue()


def test_evaluate_shows_days_done_unless_quiet(monkeypatch, calibrated):
    cfg = load_config(overrides={"line": {"shift_hours": 0.25}})
    shown = _stderr_of(monkeypatch, lambda: evaluate(cfg, calibrated, ["static"], weeks=1))
    assert "evaluate" in shown and "/20" in shown and "day" in shown
    assert _stderr_of(monkeypatch, lambda: evaluate(cfg, calibrated, ["static"], weeks=1), enabled=False) == ""
    assert _stderr_of(monkeypatch, lambda: evaluate(cfg, calibrated, ["static"], weeks=1, progress=False)) == ""


def test_train_bar_is_silenced_by_quiet(monkeypatch, tmp_path, cfg):
    assert "train" in _stderr_of(monkeypatch, lambda: train(cfg, tmp_path / "a", progress=True))
    assert _stderr_of(monkeypatch, lambda: train(cfg, tmp_path / "b", progress=True), enabled=False) == ""


@pytest.mark.ray
def test_grid_shows_runs_done_and_writes_atomically(monkeypatch, tmp_path, calibrated):
    out = tmp_path / "grid"
    shown = _stderr_of(monkeypatch, lambda: studies.grid(load_config(), calibrated, out, steps=3, sizes=(40,)))
    assert "grid" in shown and "/18" in shown and "run" in shown
    assert sorted(f.name for f in out.iterdir()) == ["fig5_grid.png", "grid.csv"]
    assert len((out / "grid.csv").read_text().splitlines()) == 19


def test_an_interrupted_run_releases_its_folder(tmp_path, cfg, monkeypatch):
    from twin.env.mdp import WorkCellMDP

    calls = {"n": 0}
    original = WorkCellMDP.step

    def interrupted(self, action):
        calls["n"] += 1
        if calls["n"] == 30:
            raise KeyboardInterrupt
        return original(self, action)

    monkeypatch.setattr(WorkCellMDP, "step", interrupted)
    with pytest.raises(KeyboardInterrupt):
        train(cfg, tmp_path / "run", progress=False)
    assert not [f.name for f in (tmp_path / "run").iterdir() if f.name.startswith(".")]
    monkeypatch.undo()
    train(cfg, tmp_path / "run", progress=False, force=True)
    assert (tmp_path / "run" / "policy.json").is_file() and np.isfinite(
        float(_metrics(tmp_path / "run" / "metrics.csv")[-1].split(",")[1]))
