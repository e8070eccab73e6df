"""``spinal-hw train``: the loss decreases, an interrupted run resumes to exactly the result of
an uninterrupted one, checkpoints load as policies, bad input is one line and exit 2."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
import yaml

from neurovla_host.mapping import PolicyDataset
from neurovla_host.policy import build_policy, load_policy
from neurovla_host.replay import prepare_data
from neurovla_host.train import offline_error, train
from spinal_hw.config import config_from_dict
from spinal_hw.errors import CheckpointError, ConfigError, OutputError

from .conftest import CONFIGS, ROOT
from .test_cli import _expect_error, cli

SAMPLE = ROOT / "spinal_hw" / "data" / "sample"


def tiny_config(steps=30, **train):
    """The compact config shrunk everywhere, so that a step takes milliseconds."""
    data = yaml.safe_load((CONFIGS / "compact.yaml").read_text())
    data["network"].update(d_in=16, hidden=32, integrator=16)
    data["policy"] = dict(cortex_hidden=32, cortex_layers=1, cortex_heads=2, image_size=32,
                          patch_size=16, qformer_heads=2, history=8, gru_hidden=16, fuse=16,
                          head=16)
    data["train"] = {**dict(steps=steps, batch_size=16, lr=3e-3, warmup_steps=2,
                            holdout_episodes=1, checkpoint_every=1000), **train}
    return config_from_dict(data, "tiny")


@pytest.fixture(scope="module")
def sample_data():
    """Episodes 0 and 6 of the sample, prepared for the tiny policy (shared by the tests)."""
    config = tiny_config()
    dataset = PolicyDataset(SAMPLE)
    policy = build_policy(config)
    return dataset, (prepare_data(policy, dataset, [0], config),
                     prepare_data(policy, dataset, [6], config))


def test_a_short_run_decreases_the_loss_and_the_held_out_error(tmp_path, sample_data):
    dataset, data = sample_data
    summary = train(tiny_config(steps=40), dataset, tmp_path, progress=False, data=data)
    losses = json.loads((tmp_path / "metrics.json").read_text())["losses"]
    assert len(losses) == 40
    assert np.mean(losses[-5:]) < 0.8 * np.mean(losses[:5]), losses
    assert summary["held_out"]["l1"] < summary["held_out_before"]["l1"]
    assert summary["held_out_episodes"] == [6] and summary["train_episodes"] == [0]


def _state(path):
    return torch.load(path, weights_only=True)


def test_an_interrupted_run_resumes_exactly(tmp_path, sample_data):
    dataset, data = sample_data
    config = tiny_config(steps=8, checkpoint_every=3)
    train(config, dataset, tmp_path / "whole", progress=False, data=data)

    def interrupt(step, loss):
        if step == 5:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        train(config, dataset, tmp_path / "cut", progress=False, data=data, on_step=interrupt)
    cut = _state(tmp_path / "cut" / "last.pt")
    assert cut["step"] == 3 and len(cut["losses"]) == 3  # the last checkpoint, intact
    load_policy(tmp_path / "cut" / "last.pt", config)
    assert not list((tmp_path / "cut").glob(".*tmp*"))
    with pytest.raises(OutputError, match=r"cut: holds a training checkpoint \(last\.pt exists\): "
                                          r"pass --resume to continue it, --force to start "
                                          r"afresh"):
        train(config, dataset, tmp_path / "cut", progress=False, data=data)
    train(config, dataset, tmp_path / "cut", resume=True, progress=False, data=data)
    whole, resumed = _state(tmp_path / "whole" / "last.pt"), _state(tmp_path / "cut" / "last.pt")
    assert resumed["step"] == whole["step"] == 8
    assert resumed["losses"] == whole["losses"]
    for key, value in whole["state_dict"].items():
        assert torch.equal(value, resumed["state_dict"][key]), key
    a, b = _state(tmp_path / "whole" / "policy.pt"), _state(tmp_path / "cut" / "policy.pt")
    assert all(torch.equal(a[k], b[k]) for k in a)


def test_resuming_under_another_config_is_refused(tmp_path, sample_data):
    dataset, data = sample_data
    train(tiny_config(steps=2), dataset, tmp_path, progress=False, data=data)
    with pytest.raises(ConfigError, match=r"was trained with train\.lr = 0\.003, not 0\.01"):
        train(tiny_config(steps=4, lr=0.01), dataset, tmp_path, resume=True,
              progress=False, data=data)


def test_the_command_line_writes_loadable_checkpoints(tmp_path, capsys):
    cfg = tmp_path / "tiny.yaml"
    cfg.write_text(yaml.safe_dump(tiny_config().to_dict()))
    out = tmp_path / "run"
    assert cli("train", "--dataset", SAMPLE, "--config", cfg, "--out", out, "--steps", 3,
               "--seed", 1, "--json") == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["step"] == 3 and summary["seed"] == 1 and summary["policy_seed"] == 1
    assert summary["held_out_episodes"] == [7] and summary["train_episodes"] == list(range(7))
    config = tiny_config()
    import dataclasses

    config = dataclasses.replace(config, policy=dataclasses.replace(config.policy, seed=1))
    policy = load_policy(out / "policy.pt", config)
    # The held-out error in the summary is the saved policy's own.
    dataset = PolicyDataset(SAMPLE)
    held = offline_error(policy, prepare_data(policy, dataset, [7], config))
    assert held["l1"] == pytest.approx(summary["held_out"]["l1"], rel=1e-6)
    assert cli("train", "--dataset", SAMPLE, "--config", cfg, "--out", out, "--steps", 3,
               "--seed", 1, "--resume", "--json") == 0  # nothing left to run: same result
    assert json.loads(capsys.readouterr().out)["step"] == 3


def test_a_dataset_whose_dims_do_not_match_the_config(tmp_path, capsys):
    cfg = tmp_path / "c.yaml"
    cfg.write_text((CONFIGS / "compact.yaml").read_text() + "policy:\n  state_dim: 8\n")
    _expect_error(capsys, ["train", "--dataset", SAMPLE, "--config", cfg, "--out",
                           tmp_path / "o"],
                  "sample/meta/info.json: the state columns state.eef_position, "
                  "state.eef_quaternion, state.gripper_width, state.wrench give 14 elements "
                  f"(mapping spinal_arm7_pick_place.yaml), but {cfg} field 'policy.state_dim' "
                  "is 8", tmp_path / "o")
    cfg.write_text((CONFIGS / "compact.yaml").read_text().replace("d_out: 7", "d_out: 6"))
    _expect_error(capsys, ["train", "--dataset", SAMPLE, "--config", cfg, "--out",
                           tmp_path / "o"],
                  "the action columns action.delta_eef_position, action.delta_eef_rotation, "
                  f"action.gripper_close give 7 elements (mapping spinal_arm7_pick_place.yaml), "
                  f"but {cfg} field 'network.d_out' is 6", tmp_path / "o")


def test_a_bad_train_field_names_it(tmp_path, capsys):
    cfg = tmp_path / "c.yaml"
    cfg.write_text((CONFIGS / "compact.yaml").read_text() + "train:\n  batch_size: 0\n")
    _expect_error(capsys, ["train", "--dataset", SAMPLE, "--config", cfg, "--out",
                           tmp_path / "o"],
                  f"{cfg}: train.batch_size must be in [1, 65536], not 0", tmp_path / "o")


# ----------------------------------------------------------------------------------------
# atomic checkpoints, torn checkpoints, foreign output directories


def _steps(out):
    """The step each file of the checkpoint in ``out`` is at (policy.pt: by its sha256)."""
    import hashlib

    manifest = json.loads((out / "checkpoint.json").read_text())
    policy_ok = (hashlib.sha256((out / "policy.pt").read_bytes()).hexdigest()
                 == manifest["files"]["policy.pt"])
    return {"last.pt": _state(out / "last.pt")["step"],
            "metrics.json": json.loads((out / "metrics.json").read_text())["step"],
            "checkpoint.json": manifest["step"], "policy.pt matches": policy_ok}


def test_a_kill_between_the_files_of_a_checkpoint_leaves_the_previous_one_whole(
        tmp_path, sample_data, monkeypatch):
    from neurovla_host import train as train_mod

    dataset, data = sample_data
    config = tiny_config(steps=6, checkpoint_every=3)
    save = train_mod._save_torch
    calls = []

    def dies_on_the_second_policy(obj, path):
        calls.append(path.name)
        if calls.count("policy.pt") == 2:
            raise KeyboardInterrupt  # as if killed after last.pt of step 6 was written
        save(obj, path)

    monkeypatch.setattr(train_mod, "_save_torch", dies_on_the_second_policy)
    out = tmp_path / "run"
    with pytest.raises(KeyboardInterrupt):
        train(config, dataset, out, progress=False, data=data)
    assert calls == ["last.pt", "policy.pt", "last.pt", "policy.pt"]
    assert _steps(out) == {"last.pt": 3, "metrics.json": 3, "checkpoint.json": 3,
                           "policy.pt matches": True}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]  # no half-written sibling
    monkeypatch.setattr(train_mod, "_save_torch", save)
    summary = train(config, dataset, out, resume=True, progress=False, data=data)
    assert summary["step"] == 6
    assert _steps(out) == {"last.pt": 6, "metrics.json": 6, "checkpoint.json": 6,
                           "policy.pt matches": True}


def test_a_kill_between_the_two_renames_resumes_from_the_previous_checkpoint(
        tmp_path, sample_data):
    import subprocess
    import sys

    dataset, data = sample_data
    config = tiny_config(steps=2, checkpoint_every=1)
    out = tmp_path / "run"
    train(config, dataset, out, progress=False, data=data)
    # What a SIGKILL between "OUT -> .OUT.old-PID" and ".OUT.tmp-PID -> OUT" leaves behind.
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True).stdout.strip()
    out.rename(tmp_path / f".run.old-{dead}")
    config = tiny_config(steps=3, checkpoint_every=1)
    assert train(config, dataset, out, resume=True, progress=False, data=data)["step"] == 3
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_resume_refuses_a_torn_checkpoint(tmp_path, sample_data):
    dataset, data = sample_data
    a, b = tmp_path / "a", tmp_path / "b"
    train(tiny_config(steps=2), dataset, a, progress=False, data=data)
    train(tiny_config(steps=3), dataset, b, progress=False, data=data)
    config = tiny_config(steps=4)
    (a / "policy.pt").write_bytes((b / "policy.pt").read_bytes())
    with pytest.raises(CheckpointError, match=r"a/policy\.pt: differs from the checkpoint of "
                                              r"step 2 \(.*checkpoint\.json: a torn "
                                              r"checkpoint") as info:
        train(config, dataset, a, resume=True, progress=False, data=data)
    assert "\n" not in str(info.value)
    (a / "checkpoint.json").unlink()
    with pytest.raises(CheckpointError, match=r"checkpoint\.json: missing, so .*a is not one "
                                              r"complete checkpoint"):
        train(config, dataset, a, resume=True, progress=False, data=data)
    (a / "last.pt").unlink()
    with pytest.raises(CheckpointError, match=r"last\.pt: no checkpoint to resume from"):
        train(config, dataset, a, resume=True, progress=False, data=data)
    # JSON, but not a mapping: the same refusal, not an AttributeError.
    for text in ("{}", "[1, 2]", "3", "null"):
        (b / "checkpoint.json").write_text(text)
        with pytest.raises(CheckpointError, match=r"not a spinal-hw train checkpoint "
                                                  r"manifest"):
            train(config, dataset, b, resume=True, progress=False, data=data)


def test_resume_names_the_option_that_changed_a_field(tmp_path, sample_data):
    """`train --resume --seed 5` said "was trained with policy.seed = 0, not 5: resume under
    the same config", of a config file the user had not changed. The field an option sets
    (--seed, --qat) names the option; any other field the config alone."""
    dataset, data = sample_data
    train(tiny_config(steps=2), dataset, tmp_path, progress=False, data=data)
    cases = [(tiny_config(steps=3, seed=5), "train.seed = 0, not 5 (set by --seed or the "
                                            "config): resume under the same config and --seed"),
             (tiny_config(steps=3, qat=True), "train.qat = False, not True (set by --qat or "
                                              "the config): resume under the same config and "
                                              "--qat"),
             (tiny_config(steps=3, lr=1e-3), "train.lr = 0.003, not 0.001: resume under the "
                                             "same config")]
    for config, message in cases:
        with pytest.raises(ConfigError) as info:
            train(config, dataset, tmp_path, resume=True, progress=False, data=data)
        assert str(info.value) == f"{tmp_path / 'last.pt'} was trained with {message}"


def test_an_out_directory_holding_the_dataset_or_config_is_refused_even_forced(tmp_path,
                                                                              capsys):
    """`train --dataset run/ds -o run --force` replaced run whole and deleted the dataset
    it trained on (and so a config file inside it)."""
    import shutil

    out = tmp_path / "run"
    shutil.copytree(SAMPLE, out / "ds")
    shutil.copy(CONFIGS / "compact.yaml", out / "cfg.yaml")
    before = sorted(str(p.relative_to(out)) for p in out.rglob("*"))
    dataset = PolicyDataset(out / "ds")
    for inputs, force in (((), True), ((), False), ((out / "cfg.yaml",), True)):
        with pytest.raises(OutputError, match=r"run: is or holds the input .*; refusing"):
            train(tiny_config(steps=1), dataset, out, progress=False, force=force,
                  inputs=inputs)
    assert sorted(str(p.relative_to(out)) for p in out.rglob("*")) == before
    # The command names its config file and mapping as inputs too.
    cfg = out / "cfg.yaml"
    _expect_error(capsys, ["train", "--dataset", SAMPLE, "--config", cfg, "--steps", 1,
                         "-o", out, "--force"], "is or holds the input", out / "never")


def test_a_foreign_out_directory_is_refused_unless_forced(tmp_path, sample_data):
    dataset, data = sample_data
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("keep me")
    with pytest.raises(OutputError, match=r"mine: exists and is not a training output "
                                          r"directory; refusing to replace it"):
        train(tiny_config(steps=2), dataset, out, progress=False, data=data)
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]
    train(tiny_config(steps=2), dataset, out, progress=False, data=data, force=True)
    assert sorted(p.name for p in out.iterdir()) == ["checkpoint.json", "last.pt",
                                                     "metrics.json", "policy.pt"]
    # force also starts afresh over a previous run
    summary = train(tiny_config(steps=1), dataset, out, progress=False, data=data, force=True)
    assert summary["step"] == 1 and _steps(out)["last.pt"] == 1
