"""Commanded acceleration and jerk: known answers on synthetic sequences, the policy with and
without the cerebellum on a recorded episode, the command line and its bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
import yaml

from neurovla_host.mapping import PolicyDataset
from neurovla_host.policy import build_policy, save_policy
from neurovla_host.replay import DatasetWriteBack, prepare_data
from neurovla_host.smoothness import channel_groups, derivatives, measure, smoothness
from spinal_hw.errors import InputError
from spinal_hw.paths import MAPPINGS_DIR

from .test_cli import _expect_error, cli
from .test_train import SAMPLE, tiny_config

ARM7_MAPPING = MAPPINGS_DIR / "spinal_arm7_pick_place.yaml"


def test_a_quadratic_displacement_has_constant_jerk():
    dt, k = 0.005, 1e-6
    t = np.arange(50, dtype=np.float64)[:, None]
    actions = np.hstack([k * t ** 2, -3 * k * t ** 2])  # displacement per step
    acc, jerk = derivatives(actions, dt)
    np.testing.assert_allclose(acc[:, 0], k * (2 * t[:-1, 0] + 1) / dt ** 2, rtol=1e-9)
    np.testing.assert_allclose(jerk, np.broadcast_to([2 * k, -6 * k], jerk.shape) / dt ** 3,
                               rtol=1e-6)
    out = smoothness([actions], dt, {"a": [0], "b": [1], "both": [0, 1]})
    assert out["a"]["jerk"] == pytest.approx(2 * k / dt ** 3)
    assert out["both"]["jerk"] == pytest.approx(4 * k / dt ** 3)
    assert out["b"]["acceleration"] == pytest.approx(3 * k * 49 / dt ** 2)  # mean 2t+1, t<49


def test_constant_commands_are_smooth_and_episodes_are_not_joined():
    dt = 0.01
    first, second = np.full((20, 1), 0.3), np.full((30, 1), -0.7)
    out = smoothness([first, second], dt, {"x": [0]})
    assert out["x"] == {"acceleration": 0.0, "jerk": 0.0}
    joined = smoothness([np.vstack([first, second])], dt, {"x": [0]})
    assert joined["x"]["jerk"] > 0
    with pytest.raises(InputError, match=r"actions \[T >= 3, n\]"):
        derivatives(np.zeros((2, 3)), dt)


@pytest.fixture(scope="module")
def tiny_policy(tmp_path_factory):
    config = tiny_config()
    d = tmp_path_factory.mktemp("smooth")
    (d / "tiny.yaml").write_text(yaml.safe_dump(config.to_dict()))
    policy = build_policy(config)
    save_policy(policy, d / "policy.pt")
    return d, config, policy


def test_the_policy_with_and_without_the_cerebellum(tiny_policy):
    _, config, policy = tiny_policy
    dataset = PolicyDataset(SAMPLE)
    report = measure(policy, dataset, [2], config)
    assert report["channels"] == {"delta_eef_position": [0, 1, 2],
                                  "delta_eef_rotation": [3, 4, 5]}
    assert report["dt_s"] == pytest.approx(1 / 200) and report["steps"] == 1279
    episode = dataset.episode(2)
    assert report["recorded"] == smoothness([episode.raw_actions], 1 / 200,
                                            report["channels"])
    # The same figures from the tiers called by hand: the executed (first) action of the
    # refinement's last pass, and of the spinal SNN on the bare Q-Former tokens.
    data = prepare_data(policy, dataset, [2], config)
    ep = data.episodes[0]
    memory, mask, history = data.observations(ep, np.arange(ep.steps))
    with torch.no_grad():
        tokens = policy.layer_qformer(memory, mask)
        with_ = policy.act(tokens, history, None, DatasetWriteBack(dataset)).actions[-1]
        without = policy.spinal(tokens)
    for key, actions in (("with_cerebellum", with_), ("without_cerebellum", without)):
        expected = smoothness([dataset.unnormalize_actions(actions[:, 0].numpy())], 1 / 200,
                              report["channels"])
        for name, values in expected.items():
            assert report[key][name] == pytest.approx(values, rel=1e-5), (key, name)
    for name in report["channels"]:
        w, wo = report["with_cerebellum"][name]["jerk"], \
            report["without_cerebellum"][name]["jerk"]
        change = report["jerk_change_pct"][name]
        assert change is None if wo == 0 else change == pytest.approx(100 * (w - wo) / wo)


def test_the_command_line(tiny_policy, capsys):
    d, _, _ = tiny_policy
    args = ["smoothness", "--policy", d / "policy.pt", "--config", d / "tiny.yaml",
            "--episodes", "2", "--channels", "gripper"]
    assert cli(*args, "--json") == 0
    report = json.loads(capsys.readouterr().out)
    assert report["channels"] == {"gripper": [6]} and report["episodes"] == [2]
    assert cli(*args) == 0
    assert "gripper" in capsys.readouterr().out
    _expect_error(capsys, ["smoothness", "--policy", d / "policy.pt", "--config",
                           d / "tiny.yaml", "--channels", "elbow"],
                  f"--channels: no action channel 'elbow' in the mapping {ARM7_MAPPING} (it "
                  "has ['delta_eef_position', 'delta_eef_rotation', 'gripper'])", d / "never")
    assert channel_groups(PolicyDataset(SAMPLE), ["gripper"]) == {"gripper": [6]}


def test_a_bad_channel_is_refused_before_the_policy_loads(tiny_policy, capsys):
    """The policy file is never read: a missing one would otherwise be the error."""
    d, _, _ = tiny_policy
    _expect_error(capsys, ["smoothness", "--policy", d / "no-such-policy.pt", "--config",
                           d / "tiny.yaml", "--channels", "elbow"],
                  "--channels: no action channel 'elbow' in the mapping ", d / "never")


@pytest.mark.parametrize("text", ["", " ", "gripper,", ",gripper"])
def test_an_empty_channel_list_is_refused_not_read_as_the_default(tiny_policy, capsys, text):
    """`--channels ""` measured the default channels and exited 0; then it was refused
    naming the mapping file ("mapping.yaml: no action channel ''"), not the option at
    fault. It names --channels now, and an empty name in the list too."""
    d, _, _ = tiny_policy
    _expect_error(capsys, ["smoothness", "--policy", d / "policy.pt", "--config",
                           d / "tiny.yaml", "--channels", text],
                  "--channels must list action channels, comma-separated, not an empty name "
                  "(the mapping ", d / "never")
