"""``spinal-hw cosim``: the whole policy on the recorded episodes with the Verilog on
Verilator, bit-exact at every step; a simulator that dies keeps the steps done; bad input is
one line, exit 2, nothing written."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from neurovla_host import cosim
from neurovla_host.accelerators import make_accelerator
from spinal_hw.errors import SimulatorError

from .conftest import CONFIGS
from .test_cli import _expect_error, cli
from .test_lerobot import DATA, copy_dataset


def _rows(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def test_all_four_episodes_are_bit_exact_on_verilator(tmp_path, capsys):
    out = tmp_path / "cosim"
    # In this process (the episodes on a cluster: tests/test_executor.py).
    assert cli("cosim", "--dataset", DATA, "--max-steps", 5, "--scheduler", "local", "--out",
               out, "--json") == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["episodes"] == [0, 1, 2, 3]
    assert summary["steps"] == 20 and summary["bit_exact_steps"] == 20
    assert summary["backend"] == "verilator" and summary["clock_mhz"] == 20.0
    assert summary["latency_ms_at_clock"] == summary["cycles_max"] / 20e3
    assert summary["control_period_ms"] == pytest.approx(1000 / 30)
    assert summary["fits_control_period"] is True
    assert summary["missing_channels"] == ["state.wrench"]
    assert summary["cortex_calls"] == 4  # step 0 of each episode (runtime.cortex_every 10)
    for key in ("action_rmse_quant_vs_float", "action_max_abs_quant_vs_float",
                "cycles_mean"):
        assert key in summary
    # Energy from the RTL's own counters: two refinement passes per control step.
    energy = summary["energy"]
    assert energy["inferences"] == 40
    assert energy["events"]["cycles"] * 2 == pytest.approx(summary["cycles_mean"])
    assert energy["energy_uj_per_control_step"] == pytest.approx(2 * energy["energy_uj"])
    # Beside them, the design's resources (analytic model) and energy on every family.
    assert summary["resources_source"] == "model"
    for family in ("xilinx7", "ecp5", "ice40"):
        assert all(summary["resources"][family][r] > 0 for r in ("lut", "ff", "bram", "dsp"))
        assert summary["energy_per_family"][family]["inferences"] == 40
    assert summary["energy_per_family"]["xilinx7"] == energy
    sat = summary["saturations"]
    assert len(sat["current"]) == len(sat["membrane"]) == len(summary["design"]["layers"])
    assert sat["total"] == sum(sat["current"]) + sum(sat["membrane"]) + sat["output"]
    rows = _rows(out / "steps.csv")
    assert len(rows) == 20 and all(r["bit_exact"] == "1" for r in rows)
    assert {int(r["cycles"]) for r in rows} <= set(range(1, summary["cycles_max"] + 1))
    for name in ("actions.png", "cycles.png", "raster.png", "summary.json", "report.html",
                 "report.md"):
        assert (out / name).stat().st_size > 0
    assert (out / "artifact" / "manifest.json").is_file()


class _DiesAt:
    """The golden backend, except that inference ``n`` raises like a dead simulator."""

    def __init__(self, inner, n):
        self.inner, self.n, self.calls = inner, n, 0

    def infer(self, latents):
        self.calls += 1
        if self.calls == self.n:
            raise SimulatorError(f"verilator session: the simulator died during request {self.n}")
        return self.inner.infer(latents)

    def close(self):
        self.inner.close()


def test_a_simulator_that_dies_keeps_the_steps_done(tmp_path, capsys, monkeypatch):
    def dying(name, artifact, **kw):
        accel = make_accelerator("golden", artifact)
        return _DiesAt(accel, 3) if name == "icarus" else accel

    monkeypatch.setattr(cosim, "make_accelerator", dying)
    monkeypatch.setattr(cosim, "CHUNK", 2)
    out = tmp_path / "c"
    code = cli("cosim", "--dataset", DATA, "--backend", "icarus", "--episodes", "1",
               "--max-steps", 5, "--out", out)
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1
    # Two steps a chunk, two refinement passes (requests) a chunk: request 3 is the first
    # pass of steps 2 and 3, so the chunk of steps 0 and 1 is kept.
    assert "died during request 3 (at control step 2; the 2 steps done are in" in err
    assert [r["step"] for r in _rows(out / "steps.csv")] == ["0", "1"]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["died_at_step"] == 2 and summary["steps"] == 2


def test_the_saturations_are_summed_over_every_inference():
    from quantize.backends import Result

    def result(current, membrane, output):
        z = np.zeros((1, 1, 1))
        return Result(z, z.astype(int), z.astype(int), sat_current=np.array(current),
                      sat_membrane=np.array(membrane), sat_output=output)

    got = cosim._saturations([result([1, 0, 2], [0, 3, 0], 4), result([0, 5, 0], [1, 0, 0], 0)])
    assert got == {"current": [1, 5, 2], "membrane": [1, 3, 0], "output": 4, "total": 16}


def test_an_episode_the_dataset_lacks(tmp_path, capsys):
    _expect_error(capsys, ["cosim", "--episodes", "0,9", "--out", tmp_path / "o"],
                  "--episodes: episode 9 is not in", tmp_path / "o")


def test_a_config_whose_state_does_not_match_the_mapping(tmp_path, capsys):
    cfg = tmp_path / "c.yaml"
    cfg.write_text((CONFIGS / "compact.yaml").read_text() + "policy:\n  state_dim: 8\n")
    _expect_error(capsys, ["cosim", "--dataset", DATA, "--config", cfg, "--out",
                           tmp_path / "o"],
                  "neurovla_sim_pick_place/meta/info.json: the state columns state.eef_position, "
                  "state.eef_quaternion, state.gripper_width, state.wrench give 14 elements "
                  f"(mapping neurovla_sim_pick_place.yaml), but {cfg} field 'policy.state_dim' "
                  "is 8", tmp_path / "o")


def test_a_policy_of_another_size_names_the_key(tmp_path, capsys):
    cfg = tmp_path / "c.yaml"
    cfg.write_text((CONFIGS / "compact.yaml").read_text() + "policy:\n  fuse: 32\n")
    _expect_error(capsys, ["cosim", "--config", cfg, "--out", tmp_path / "o"],
                  "compact.pt: key 'cerebellum.action_proj.1.weight' has shape [64, 64], "
                  "the config needs [32, 64]", tmp_path / "o")


def test_a_wrong_fps(tmp_path, capsys):
    root = copy_dataset(tmp_path, info={"fps": "thirty"})
    _expect_error(capsys, ["cosim", "--dataset", root, "--out", tmp_path / "o"],
                  "info.json: field 'fps' must be a positive number, not 'thirty'",
                  tmp_path / "o")


def test_a_corrupt_parquet(tmp_path, capsys):
    root = copy_dataset(tmp_path)
    (root / "data/chunk-000/episode_000000.parquet").write_bytes(b"PAR1 not really")
    _expect_error(capsys, ["cosim", "--dataset", root, "--backend", "golden",
                           "--out", tmp_path / "o"],
                  "episode_000000.parquet: cannot read parquet", tmp_path / "o")


def test_the_default_is_the_shipped_sample_with_its_wrench(tmp_path, capsys):
    from neurovla_host.recorder import DEFAULT_SAMPLE

    out = tmp_path / "s"
    assert cli("cosim", "--backend", "golden", "--episodes", "1", "--max-steps", 30,
               "--out", out, "--json") == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["dataset"] == str(DEFAULT_SAMPLE)
    assert summary["missing_channels"] == [] and summary["control_hz"] == 200
    assert summary["steps"] == summary["bit_exact_steps"] == 30


def test_reflex_latency_is_the_recorded_response_plus_the_accelerator():
    from neurovla_host.cosim import _reflex
    from neurovla_host.mapping import PolicyDataset
    from neurovla_host.recorder import DEFAULT_SAMPLE

    dataset = PolicyDataset(DEFAULT_SAMPLE)
    data = dataset.episode(1)  # the recording alone, no frames
    names = dataset.action_names
    # Rows whose "RTL" actions are the expert's own: it withdraws on the onset row.
    rows = [{"episode": 1, "cycles": 1000 + s,
             **{f"rtl.{n}": float(data.actions[s, k]) for k, n in enumerate(names)}}
            for s in range(400)]
    out = _reflex(dataset, [1], rows, clock=20.0)
    (contact,) = out["reflex_contacts"]
    assert contact["onset_step"] == 181  # the recorder's contact at 0.905 s, 200 Hz
    assert contact["latency_ms"] == pytest.approx((1000 + 181) / 20e3)
    assert out["reflex_latency_ms"] == contact["latency_ms"] and out["reflex_missed"] == 0
    # A policy that never moves does not withdraw: no latency, one missed contact.
    zero = dataset.normalize_actions(np.zeros(len(names)))
    still = [{**r, **{f"rtl.{n}": float(zero[k]) for k, n in enumerate(names)}} for r in rows]
    out = _reflex(dataset, [1], still, clock=20.0)
    assert out["reflex_latency_ms"] is None and out["reflex_missed"] == 1


def test_a_missing_video(tmp_path, capsys):
    root = copy_dataset(tmp_path)  # meta and parquet only: the episode's mp4 is absent
    _expect_error(capsys, ["cosim", "--dataset", root, "--backend", "golden",
                           "--out", tmp_path / "o"],
                  "episode_000000.mp4: cannot decode video for camera 'video.ego_view'",
                  tmp_path / "o")


# ----------------------------------------------------------------------------------------
# the library boundary: foreign artifacts, option ranges, foreign output directories


@pytest.fixture(scope="module")
def compact():
    from neurovla_host.mapping import PolicyDataset
    from neurovla_host.policy import load_policy
    from spinal_hw.config import load_config

    from .conftest import ROOT

    config = load_config(CONFIGS / "compact.yaml")
    return config, load_policy(ROOT / "spinal_hw/policies/compact.pt", config), PolicyDataset(DATA)


def _artifact(spinal, config, out):
    from quantize.flow import quantize_to_directory
    from quantize.latents import synthetic_latents

    net = spinal.net
    cal = synthetic_latents(32, net.timesteps, net.d_in, 0)
    return quantize_to_directory(spinal, config, cal, cal, "synthetic", out, provenance={})[0]


def test_an_artifact_of_another_policy_is_refused(compact, tmp_path):
    import dataclasses

    from neurovla_host.policy import build_policy
    from spinal_hw.errors import ArtifactError

    config, policy, dataset = compact
    other = build_policy(dataclasses.replace(
        config, policy=dataclasses.replace(config.policy, seed=7)))
    foreign = _artifact(other.spinal, config, tmp_path / "foreign")
    with pytest.raises(ArtifactError, match=r"foreign: was quantised from other spinal weights "
                                            r"than the policy \(compact\.pt\) \(key '.*' "
                                            r"differs\)") as info:
        cosim.cosimulate(policy, config, dataset, [0], "golden", tmp_path / "o",
                         artifact=foreign, max_steps=1, progress=False,
                         policy_source="compact.pt")
    assert "\n" not in str(info.value) and not (tmp_path / "o").exists()
    # one weight changed by one ulp is another network too
    import torch

    same = _artifact(policy.spinal, config, tmp_path / "same")
    cosim.check_artifact(same, policy)
    nudged = type(policy.spinal).from_state_dict(policy.spinal.state_dict(), policy.spinal.net)
    with torch.no_grad():
        nudged.fc3.bias[0] = torch.nextafter(nudged.fc3.bias[0], torch.tensor(9.0))
    with pytest.raises(ArtifactError, match=r"key 'fc3\.bias' differs"):
        cosim.check_artifact(_artifact(nudged, config, tmp_path / "nudged"), policy)


def test_an_artifact_of_another_shape_or_window_is_refused(compact, tmp_path):
    import dataclasses

    from quantize.spinal import build_model
    from spinal_hw.errors import ArtifactError

    config, policy, _ = compact
    net = policy.spinal.net
    wide = _artifact(build_model(dataclasses.replace(net, hidden=net.hidden + 8), 0), config,
                     tmp_path / "wide")
    with pytest.raises(ArtifactError, match=rf"wide: network\.hidden is {net.hidden + 8}, but "
                                            rf"the policy's spinal SNN has {net.hidden}"):
        cosim.check_artifact(wide, policy)
    t = net.timesteps + 1
    longer = _artifact(build_model(dataclasses.replace(net, timesteps=t), 0),
                       config.with_network(dataclasses.replace(net, timesteps=t)),
                       tmp_path / "longer")
    with pytest.raises(ArtifactError, match=rf"network\.timesteps is {t}, but"):
        cosim.check_artifact(longer, policy)


def test_this_policys_artifact_runs(compact, tmp_path):
    config, policy, dataset = compact
    own = _artifact(policy.spinal, config, tmp_path / "own")
    summary, rows, _ = cosim.cosimulate(policy, config, dataset, [1], "golden", tmp_path / "o",
                                        artifact=own, max_steps=2, progress=False)
    assert summary["steps"] == summary["bit_exact_steps"] == len(rows) == 2


@pytest.mark.parametrize("options, message", [
    ({"max_steps": 0}, r"max_steps \(--max-steps\) must be an integer >= 1, or None for "
                       r"whole episodes, not 0"),
    ({"max_steps": -3}, r"max_steps .* not -3"),
    ({"max_steps": 2.5}, r"max_steps .* not 2\.5"),
    ({"max_steps": True}, r"max_steps .* not True"),
    ({"sim_timeout_s": 0}, r"sim_timeout_s must be a positive number of seconds, not 0"),
    ({"sim_timeout_s": float("nan")}, r"sim_timeout_s .* not nan"),
    ({"episodes": []}, r"episodes \(--episodes\) must name at least one episode"),
    ({"episodes": [1, 0, 1]}, r"episode 1 is given twice"),
    ({"raster_step": -1}, r"raster_step \(--raster-step\) must be an integer >= 0, or None "
                          r"for no raster, not -1"),
    ({"raster_step": 1.0}, r"raster_step .* not 1\.0"),
    ({"raster_step": 2, "max_steps": 2}, r"raster_step \(--raster-step\) must be a row of "
                                         r"steps\.csv, in \[0, 1\] for the 2 steps "
                                         r"co-simulated, not 2"),
    ({"raster_step": 4, "max_steps": 2, "episodes": [0, 1]}, r"in \[0, 3\] for the 4 steps"),
])
def test_out_of_range_options_are_refused_before_anything_runs(compact, tmp_path, options,
                                                                 message):
    from spinal_hw.errors import InputError

    config, policy, dataset = compact
    kwargs = {"episodes": [0], **options}
    episodes = kwargs.pop("episodes")
    with pytest.raises(InputError, match=message) as info:
        cosim.cosimulate(policy, config, dataset, episodes, "golden", tmp_path / "o",
                         progress=False, **kwargs)
    assert "\n" not in str(info.value) and not (tmp_path / "o").exists()


def test_the_step_count_of_a_parallel_run_is_the_loaded_episodes(compact):
    """A parallel run checks --raster-step before its workers load the episodes: the steps
    it counts from the recorded rows are those the loaded episodes replay."""
    from neurovla_host.replay import load_episodes

    config, policy, dataset = compact
    for max_steps in (3, None):
        loaded = load_episodes(dataset, [0, 1], policy, config, max_steps)
        steps = sum(e.steps for e in loaded)
        assert cosim._step_count(dataset, [0, 1], max_steps, []) == steps
        assert cosim._step_count(dataset, [0, 1], max_steps, loaded) == steps
    assert cosim._step_count(dataset, [0, 1], 3, []) == 6


def test_a_foreign_out_directory_is_refused_unless_forced(compact, tmp_path):
    from spinal_hw.errors import OutputError

    config, policy, dataset = compact
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("keep me")
    with pytest.raises(OutputError, match=r"mine: exists and is not a cosim output directory"):
        cosim.cosimulate(policy, config, dataset, [1], "golden", out, max_steps=1,
                         progress=False)
    with pytest.raises(OutputError, match=r"mine: exists and is not a cosim output directory"):
        cosim.write_outputs(out, {"steps": 0}, [])
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]
    summary, rows, _ = cosim.cosimulate(policy, config, dataset, [1], "golden", out,
                                        max_steps=1, progress=False, force=True)
    cosim.write_outputs(out, summary, rows, force=True)
    # a previous cosim output (even one that died before its summary) is replaced
    assert cosim.is_cosim_output(out)
    (out / "summary.json").unlink()
    (out / "notes.txt").unlink()
    assert cosim.is_cosim_output(out)
    cosim.write_outputs(out, summary, rows)
    assert json.loads((out / "summary.json").read_text())["steps"] == 1


class _Perturbed:
    """The golden backend, with inference ``k`` of call ``c`` off by one in ``field``."""

    def __init__(self, inner, faults):
        self.inner, self.faults, self.calls = inner, faults, 0

    def infer(self, latents):
        import dataclasses

        result = self.inner.infer(latents)
        for call, k, field in self.faults:
            if call == self.calls:
                bad = getattr(result, field).copy()
                bad[k] += 1
                result = dataclasses.replace(result, **{field: bad})
        self.calls += 1
        return result


def test_a_replayed_chunk_is_the_runtimes_step_by_step_run(compact, tmp_path):
    """``replay_chunk`` runs 12 steps at once (a second cortex frame at step 10, the
    write-back between passes) and gives each step what the runtime's step-by-step loop with
    its per-step references gives: the cortex steps, the latents up to float rounding of
    batched products, the accelerator's integer actions and spike counts wherever the input
    words are the same, the bit-exact flags and the float policy's actions; and it flags
    exactly the steps with a pass that differs from the golden model in its actions or its
    spike counts."""
    from neurovla_host.replay import DatasetWriteBack, load_episodes
    from neurovla_host.runtime import PolicyRuntime
    from quantize.backends import get_backend

    config, policy, dataset = compact
    artifact = _artifact(policy.spinal, config, tmp_path / "art")
    episode, = load_episodes(dataset, [1], policy, config, 12)
    write_back = DatasetWriteBack(dataset)
    every = config.runtime.cortex_every
    with make_accelerator("golden", artifact) as accel, \
            make_accelerator("golden", artifact) as ref:
        rt = PolicyRuntime(policy, accel, config.runtime, reference=ref, float_reference=True,
                           write_back=write_back)
        rt.reset(episode.data.task)
        records = [rt.step(state, image) for _, state, image in episode.observations()]
        rt.close()
        golden = get_backend("golden")(artifact)
        steps = np.arange(12)
        chunk = cosim.replay_chunk(policy, accel, golden, episode, steps, write_back)
    assert [r.cortex_ran for r in records] == [s % every == 0 for s in steps]
    assert [s in episode.images for s in steps] == [r.cortex_ran for r in records]
    assert all(r.bit_exact for r in records) and chunk.bit_exact.tolist() == [True] * 12
    for p in range(2):
        mine = chunk.latents[p]
        theirs = np.concatenate([r.latents[p] for r in records])
        np.testing.assert_allclose(mine, theirs, rtol=0, atol=1e-5)
        same = [np.array_equal(golden.golden.quantize_input(mine[i:i + 1])[0],
                               golden.golden.quantize_input(theirs[i:i + 1])[0])
                for i in steps]
        assert sum(same) >= 10, same
        for i in np.flatnonzero(same):
            assert np.array_equal(chunk.passes[p].actions_int[i],
                                  records[i].passes[p].actions_int[0])
            assert np.array_equal(chunk.passes[p].spike_counts[i],
                                  records[i].passes[p].spike_counts[0])
    np.testing.assert_allclose(chunk.float_actions, np.stack([r.float_actions for r in records]),
                               rtol=0, atol=1e-4)
    assert chunk.cycles is not None and chunk.cycles.shape == (12,)
    assert set(chunk.timing) == {"cortex", "cerebellum", "accelerator", "reference",
                                 "float_policy", "total"}
    # A pass that parts from the golden model flags its step, and only its step.
    with make_accelerator("golden", artifact) as accel:
        faulty = _Perturbed(accel, [(1, 3, "actions_int"), (0, 7, "spike_counts")])
        chunk = cosim.replay_chunk(policy, faulty, golden, episode, steps, write_back)
    assert np.flatnonzero(~chunk.bit_exact).tolist() == [3, 7]


def test_without_a_scheduler_the_episodes_run_here_unless_the_environment_names_one(
        compact, tmp_path, monkeypatch):
    """No ``--scheduler``: one episode after another in this process (a local cluster costs
    more than the replay it splits); ``$SPINAL_HW_SCHEDULER`` still picks a pool."""
    import spinal_hw.executor as ex

    class Opened(Exception):
        pass

    def open_pool(scheduler, **kw):
        raise Opened(scheduler)

    config, policy, dataset = compact
    monkeypatch.setattr(ex, "open_pool", open_pool)
    monkeypatch.delenv(ex.SCHEDULER_ENV, raising=False)
    _, rows, _ = cosim.cosimulate(policy, config, dataset, [0, 1], "golden",
                                  tmp_path / "o", max_steps=1, progress=False,
                                  scheduler=None)
    assert [(r["episode"], r["step"]) for r in rows] == [(0, 0), (1, 0)]
    monkeypatch.setenv(ex.SCHEDULER_ENV, "dask-local")
    monkeypatch.setattr(ex, "machine_workers", lambda: 2)
    with pytest.raises(Opened, match="dask-local"):
        cosim.cosimulate(policy, config, dataset, [0, 1], "golden", tmp_path / "p",
                         max_steps=1, progress=False, scheduler=None)
