"""The ``spinal-hw`` command line: the flow end to end, and bad input -> exit 2, no output."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from spinal_hw.cli import main

from .conftest import CONFIGS, ROOT

COMMANDS = ["init", "latents", "quantize", "run", "compare", "generate", "verify"]


def cli(*args) -> int:
    return main([str(a) for a in args])


@pytest.fixture(scope="module")
def flow(tmp_path_factory):
    """A small checkpoint, its artifact and latents, made through the CLI."""
    d = tmp_path_factory.mktemp("flow")
    cfg = d / "small.yaml"
    cfg.write_text((CONFIGS / "compact.yaml").read_text().replace("hidden: 128", "hidden: 32")
                   .replace("integrator: 128", "integrator: 16"))
    assert cli("init", "--config", cfg, "-o", d / "ckpt.pt", "--teacher-steps", "20") == 0
    assert cli("quantize", d / "ckpt.pt", "--config", cfg, "-o", d / "art") == 0
    assert cli("latents", "--config", cfg, "-n", 40, "--seed", 3, "-o", d / "x.npy") == 0
    return d


def test_console_script_help_for_every_command():
    exe = Path(sys.executable).with_name("spinal-hw")
    assert exe.exists(), "make setup installs the console script into .venv/bin"
    for command in COMMANDS:
        out = subprocess.run([exe, command, "--help"], capture_output=True, text=True,
                             check=True)
        assert "usage: spinal-hw " + command in out.stdout


def test_quantize_writes_a_complete_artifact(flow):
    art = flow / "art"
    for name in ("manifest.json", "report.json", "report.png", "float/spinal.pt"):
        assert (art / name).is_file(), name
    report = json.loads((art / "report.json").read_text())
    assert {"layers", "actions", "integrator", "input"} <= set(report)
    assert [layer["name"] for layer in report["layers"]] == [
        "lif_in", "mlp_resnet_blocks.0.ffn.2", "mlp_resnet_blocks.1.ffn.2"]


def test_run_and_compare_across_backends(flow, capsys):
    for backend in ("float", "emulation", "golden"):
        assert cli("run", "--artifact", flow / "art", "--backend", backend, "--latents",
                   flow / "x.npy", "-o", flow / f"{backend}.npz") == 0
    with np.load(flow / "golden.npz") as out:
        assert out["actions"].shape == (40, 4, 7) and out["actions"].dtype == np.float64
        assert out["actions_int"].dtype == np.int64
        assert out["spike_counts"].shape == (40, 3, 4)
    capsys.readouterr()
    assert cli("compare", flow / "golden.npz", flow / "emulation.npz", "--json") == 0
    same = json.loads(capsys.readouterr().out)
    assert same["bit_exact"] is True and same["mismatches"] == 0
    assert cli("compare", flow / "golden.npz", flow / "float.npz", "--json") == 1
    differ = json.loads(capsys.readouterr().out)
    assert differ["bit_exact"] is False and differ["mismatches"] > 0
    assert differ["actions_rmse"] > 0


def _expect_error(capsys, args, message, produced):
    code = cli(*args)
    err = capsys.readouterr().err
    assert code == 2
    assert message in err, err
    assert err.count("\n") == 1, "one line"
    assert not Path(produced).exists(), "nothing half-written"


def test_latents_of_the_wrong_shape(flow, capsys):
    bad = flow / "bad.npy"
    np.save(bad, np.zeros((3, 4, 5), dtype=np.float32))
    _expect_error(capsys, ["run", "--artifact", flow / "art", "--backend", "golden",
                           "--latents", bad, "-o", flow / "never.npz"],
                  "bad.npy: latents must be [N, 4, 64] (T = network.timesteps = 4), not "
                  "[3, 4, 5]", flow / "never.npz")


def test_nan_weights_and_missing_keys(flow, capsys):
    state = torch.load(flow / "ckpt.pt")
    state["action_model.model.fc2.weight"][0, 0] = float("nan")
    torch.save(state, flow / "nan.pt")
    _expect_error(capsys, ["quantize", flow / "nan.pt", "-o", flow / "nan_art"],
                  "key 'fc2.weight' holds NaN or Inf values", flow / "nan_art")
    del state["action_model.model.fc2.weight"]
    torch.save(state, flow / "missing.pt")
    _expect_error(capsys, ["quantize", flow / "missing.pt", "-o", flow / "missing_art"],
                  "missing key 'fc2.weight'", flow / "missing_art")
    assert not list(flow.glob(".*tmp*")), "no temporary directory left behind"


def test_unknown_yaml_field_and_contradicting_dims(flow, capsys, tmp_path):
    cfg = tmp_path / "typo.yaml"
    cfg.write_text("numerics:\n  membrane_bitz: 20\n")
    _expect_error(capsys, ["quantize", flow / "ckpt.pt", "--config", cfg, "-o",
                           tmp_path / "a"], "unknown field 'numerics.membrane_bitz'",
                  tmp_path / "a")
    cfg.write_text("network:\n  hidden: 99\n")
    _expect_error(capsys, ["quantize", flow / "ckpt.pt", "--config", cfg, "-o",
                           tmp_path / "b"], "network.hidden is 99 in the config but 32",
                  tmp_path / "b")


def test_bit_width_that_cannot_hold_the_data(flow, capsys, tmp_path):
    cfg = tmp_path / "wide.yaml"
    cfg.write_text("numerics:\n  membrane_bits: 8\n  membrane_headroom_bits: 3\n")
    _expect_error(capsys, ["quantize", flow / "ckpt.pt", "--config", cfg, "-o",
                           tmp_path / "c"], "rounds to 0 LSBs at numerics.membrane_bits = 8",
                  tmp_path / "c")


def test_compare_refuses_results_of_different_shapes(flow, capsys):
    np.savez(flow / "short.npz", actions=np.zeros((1, 4, 7)),
             actions_int=np.zeros((1, 4, 7), dtype=np.int64),
             spike_counts=np.zeros((1, 3, 4), dtype=np.int64))
    assert cli("run", "--artifact", flow / "art", "--backend", "golden", "--latents",
               flow / "x.npy", "-o", flow / "full.npz") == 0
    code = cli("compare", flow / "full.npz", flow / "short.npz")
    assert code == 2
    assert "array 'actions_int' has shape [1, 4, 7]" in capsys.readouterr().err


def test_make_demo_commands_are_the_readme_commands():
    readme = (ROOT / "README.md").read_text()
    assert "make demo" in readme and "make test" in readme
    assert "make test" in (ROOT / ".ci" / "run").read_text()
    assert os.access(ROOT / ".ci" / "run", os.X_OK)


def test_the_readme_documents_every_exit_status_and_the_inputs_rule(monkeypatch, capsys):
    """README's exit statuses stopped at 3 while Ctrl-C exits 130, and its outputs bullet
    did not say that an output never replaces or sits inside an input (e555620, 1a94b1c)."""
    from spinal_hw.cli.numerics import Latents

    def interrupted(args):
        raise KeyboardInterrupt

    monkeypatch.setattr(Latents, "run", staticmethod(interrupted))
    assert cli("latents", "--config", CONFIGS / "compact.yaml", "-o", "never.npy") == 130
    assert capsys.readouterr().err == "spinal-hw latents: interrupted\n"
    section = (ROOT / "README.md").read_text().split("### What a command may do to your "
                                                     "files")[1].split("\n### ")[0]
    bullets = {b.split("**")[1]: " ".join(b.split()) for b in section.split("\n- ")
               if b.startswith("**")}
    assert "130 interrupted (Ctrl-C" in bullets["Exit status"]
    assert "141 and no message when the reader of its output closed it" in bullets["Exit status"]
    assert ("an output never replaces or sits inside one of the command's inputs"
            in bullets["Outputs are written atomically"])


def test_rtl_backends_verify_and_generate(flow, capsys, tmp_path):
    few = tmp_path / "few.npy"
    np.save(few, np.load(flow / "x.npy")[:5])
    assert cli("run", "--artifact", flow / "art", "--backend", "amaranth", "--latents", few,
               "-o", tmp_path / "rtl.npz") == 0
    assert cli("run", "--artifact", flow / "art", "--backend", "golden", "--latents", few,
               "-o", tmp_path / "golden.npz") == 0
    with np.load(tmp_path / "rtl.npz") as out:
        assert out["cycles"].shape == (5,) and out["cycles"].min() > 0
    capsys.readouterr()
    assert cli("compare", tmp_path / "golden.npz", tmp_path / "rtl.npz", "--json") == 0
    assert json.loads(capsys.readouterr().out)["bit_exact"] is True
    assert cli("verify", "--artifact", flow / "art", "--sim", "amaranth", "--vectors", 3,
               "--json") == 0
    report = json.loads(capsys.readouterr().out)
    for key in ("bit_exact", "vectors", "mismatches", "cycles_min", "cycles_mean",
                "cycles_max", "cycle_model_exact", "latency_ms_at_clock", "clock_mhz"):
        assert key in report, key
    assert report["bit_exact"] and report["cycle_model_exact"] and report["vectors"] == 3
    assert cli("verify", "--artifact", flow / "art", "--sim", "amaranth", "--vectors", 5,
               "--vector", 3, "--waves", tmp_path / "v3.vcd", "--json") == 0
    assert json.loads(capsys.readouterr().out)["vectors"] == 1
    assert "tokens__valid" in (tmp_path / "v3.vcd").read_text()
    assert cli("generate", "--artifact", flow / "art", "-o", tmp_path / "v") == 0
    assert (tmp_path / "v" / "spinal_accel.v").is_file()


def test_generate_refuses_an_unbuildable_array_before_writing(flow, capsys, tmp_path):
    cfg = tmp_path / "cols.yaml"
    cfg.write_text("array:\n  columns: 0\n")
    _expect_error(capsys, ["generate", "--artifact", flow / "art", "--config", cfg, "-o",
                           tmp_path / "v"], "array.columns must be in [1, 4096], not 0",
                  tmp_path / "v")


def _one_line_exit(capsys, args, code, message):
    assert cli(*args) == code
    err = capsys.readouterr().err
    assert message in err, err
    assert err.count("\n") == 1, f"one line: {err!r}"


def test_an_internal_error_is_exit_3_in_one_line_and_debug_shows_the_traceback(
        monkeypatch, capsys):
    from spinal_hw.cli.numerics import Latents

    def broken(args):
        raise RuntimeError("an invariant broke\nacross two lines")

    monkeypatch.setattr(Latents, "run", staticmethod(broken))
    args = ["latents", "--config", CONFIGS / "compact.yaml", "-o", "never.npy"]
    _one_line_exit(capsys, args, 3, "internal error: RuntimeError: an invariant broke across")
    with pytest.raises(RuntimeError, match="invariant"):
        cli("--debug", *args)
    monkeypatch.setenv("SPINAL_HW_DEBUG", "1")
    with pytest.raises(RuntimeError):
        cli(*args)
    # Off is off: SPINAL_HW_DEBUG=0 showed the traceback, bool('0') being true.
    for off in ("0", "", "false", "no"):
        monkeypatch.setenv("SPINAL_HW_DEBUG", off)
        _one_line_exit(capsys, args, 3, "internal error: RuntimeError: an invariant broke")


def test_a_count_too_large_for_memory_is_bad_input_exit_2(capsys, tmp_path):
    """`latents -n 99999999999999` asks for petabytes: the user's count, not a bug (exit 3),
    refused by the parser's bound before numpy is asked for the memory."""
    out = tmp_path / "x.npy"
    with pytest.raises(SystemExit) as exit_:
        cli("latents", "--config", CONFIGS / "compact.yaml", "-n", "99999999999999", "-o", out)
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and err.count("\n") == 1, err
    assert "argument -n: must be at most 100000" in err, err
    assert not out.exists() and not list(tmp_path.iterdir())


def test_estimate_without_a_family_is_bad_input(capsys):
    """`--families ""` (or ",") printed an empty estimate and exited 0."""
    for families in ("", ",", " , "):
        _one_line_exit(capsys, ["estimate", "--config", CONFIGS / "compact.yaml", "--families",
                                families, "--no-fmax"], 2,
                       "--families: expected one or more of xilinx7, ecp5, ice40")


def test_an_empty_output_path_is_a_usage_error(capsys, tmp_path, monkeypatch):
    """`-o ""` was read as the working directory: `latents -o ""` said ': is a directory'."""
    monkeypatch.chdir(tmp_path)
    for args in (["latents", "--config", CONFIGS / "compact.yaml"], ["record"]):
        for spelling in ("-o", "--out"):
            with pytest.raises(SystemExit) as exit_:
                cli(*args, spelling, "")
            assert exit_.value.code == 2
            err = capsys.readouterr().err
            assert "argument -o/--output/--out: expected a path, not ''" in err, err
            assert err.count("\n") == 1
    assert not list(tmp_path.iterdir())


def _options(command: str) -> dict[str, tuple[str, ...]]:
    """``dest -> option strings`` of one command's parser."""
    import argparse

    from spinal_hw.cli import build_parser

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return {a.dest: tuple(a.option_strings) for a in sub.choices[command]._actions}


#: The commands that write an output, and those that print a result.
WRITERS = ("init", "latents", "quantize", "run", "generate", "size", "explore", "cosim",
           "record", "train", "policy-latents")
PRINTERS = (*WRITERS, "verify", "lockstep", "estimate", "smoothness", "compare", "cache")


def test_one_output_spelling_and_json_on_every_command():
    from spinal_hw.cli import COMMANDS as ALL

    names = [c.name for c in ALL]
    assert sorted(PRINTERS) == sorted(names)
    for command in names:
        options = _options(command)
        if command in WRITERS:
            assert options["output"] == ("-o", "--output", "--out"), command
        else:
            assert "output" not in options, command
        assert options["json"] == ("--json",), command


@pytest.mark.parametrize("spelling", ["-o", "--output", "--out"])
def test_every_output_spelling_writes_the_same_file(spelling, tmp_path, capsys):
    out = tmp_path / "x.npy"
    assert cli("latents", "--config", CONFIGS / "compact.yaml", "-n", "2", spelling, out) == 0
    assert json.loads(capsys.readouterr().out)["shape"][0] == 2
    assert np.load(out).shape[0] == 2


def test_version_and_one_line_usage_errors(capsys):
    from spinal_hw import __version__

    with pytest.raises(SystemExit) as done:
        cli("--version")
    assert done.value.code == 0 and capsys.readouterr().out.strip().endswith(__version__)
    with pytest.raises(SystemExit) as done:
        cli("verify", "--vectors", "many")
    err = capsys.readouterr().err
    assert done.value.code == 2 and err.count("\n") == 1, err
    assert "argument --vectors: expected a whole number, not 'many'" in err


@pytest.mark.parametrize("args, message", [
    (["verify", "--artifact", "a", "--sim", "verilator", "--vectors", "0"],
     "argument --vectors: must be >= 1, not 0"),
    (["verify", "--artifact", "a", "--sim", "verilator", "--vectors", "-1"],
     "argument --vectors: must be >= 1, not -1"),
    (["verify", "--artifact", "a", "--sim", "icarus", "--vector", "-2"],
     "argument --vector: must be >= 0, not -2"),
    (["latents", "--config", "c.yaml", "-n", "-3", "-o", "x.npy"],
     "argument -n: must be >= 1, not -3"),
    (["latents", "--config", "c.yaml", "-n", "0", "-o", "x.npy"],
     "argument -n: must be >= 1, not 0"),
    (["cosim", "--max-steps", "0", "--out", "o"], "argument --max-steps: must be >= 1, not 0"),
    (["size", "--config", "c.yaml", "--latency-budget-ms", "1", "--spike-rate", "1.5",
      "--out", "o"], "argument --spike-rate: must be in (0, 1], not 1.5"),
    (["train", "--dataset", "d", "--config", "c", "--out", "o", "--seed", "-1"],
     "argument --seed: must be in [0, 4294967295], not -1"),
])
def test_numeric_options_out_of_range_are_one_line_exit_2(tmp_path, monkeypatch, capsys,
                                                           args, message):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as done:
        cli(*args)
    err = capsys.readouterr().err
    assert done.value.code == 2 and err.count("\n") == 1, err
    assert message in err, err
    assert not list(tmp_path.iterdir()), "nothing written"


def test_compare_refuses_what_is_not_a_run_result(flow, capsys, tmp_path):
    good = tmp_path / "good.npz"
    assert cli("run", "--artifact", flow / "art", "--backend", "golden", "--latents",
               flow / "x.npy", "-o", good) == 0
    capsys.readouterr()
    (tmp_path / "empty.npz").write_bytes(b"")
    np.save(tmp_path / "plain.npy", np.zeros(3))
    with np.load(good) as g:
        arrays = {k: g[k] for k in g.files}
    np.savez(tmp_path / "float_int.npz", **{**arrays, "actions_int":
                                            arrays["actions_int"].astype(np.float64)})
    np.savez(tmp_path / "nan.npz", **{**arrays, "actions": np.full_like(arrays["actions"],
                                                                        np.nan)})
    np.savez(tmp_path / "none.npz", **{k: v[:0] for k, v in arrays.items() if v.ndim})
    np.savez(tmp_path / "wide.npz", **{**arrays, "actions": arrays["actions"][..., :1]})
    cases = {
        "empty.npz": "empty.npz: not a readable .npz result",
        "plain.npy": "plain.npy: a plain array, not an .npz run result",
        "float_int.npz": "array 'actions_int' must hold integers, not float64",
        "nan.npz": "nan.npz: array 'actions' holds NaN or Inf values",
        "none.npz": "none.npz: array 'actions_int' is empty",
    }
    for name, message in cases.items():
        _one_line_exit(capsys, ["compare", good, tmp_path / name], 2, message)
        _one_line_exit(capsys, ["compare", tmp_path / name, tmp_path / name], 2, message)
    _one_line_exit(capsys, ["compare", good, tmp_path / "wide.npz"], 2,
                   "array 'actions' has shape [40, 4, 1], but")
    assert cli("compare", good, good) == 0


def _writing_commands(flow: Path, out: str) -> dict[str, list]:
    """Each command that writes, with valid inputs and ``out`` as its output."""
    cfg, sample = flow / "small.yaml", ROOT / "spinal_hw" / "data" / "sample"
    return {
        "init": ["init", "--config", cfg, "-o", out],
        "latents": ["latents", "--config", cfg, "-n", 2, "-o", out],
        "quantize": ["quantize", flow / "ckpt.pt", "--config", cfg, "-o", out],
        "run": ["run", "--artifact", flow / "art", "--backend", "golden", "--latents",
                flow / "x.npy", "-o", out],
        "generate": ["generate", "--artifact", flow / "art", "-o", out],
        "cosim": ["cosim", "--dataset", sample, "--backend", "golden", "--episodes", 0,
                  "--max-steps", 1, "--out", out],
        "train": ["train", "--dataset", sample, "--config", CONFIGS / "compact.yaml",
                  "--steps", 1, "--out", out, "--json"],
        "record": ["record", "--out", out, "--episodes", 1, "--max-steps", 5],
    }


@pytest.mark.parametrize("command", ["init", "latents", "quantize", "run", "generate",
                                     "cosim", "train", "record"])
def test_an_unwritable_output_is_one_line_exit_2(flow, tmp_path, monkeypatch, capsys,
                                                 command):
    for out in ("/proc/spinal-hw-test", "/proc/1/nowhere/x"):
        # The path named is the output, or the folder above it that cannot be made.
        _one_line_exit(capsys, _writing_commands(flow, out)[command], 2, out.rsplit("/", 1)[0])
    # An output named without its suffix is written under that very name.
    if command in ("latents", "run", "init"):
        assert cli(*_writing_commands(flow, str(tmp_path / "nosuffix"))[command]) == 0
        assert [p.name for p in tmp_path.iterdir()] == ["nosuffix"]
        (tmp_path / "nosuffix").unlink()
    # The working directory is never replaced, by a directory or by a file.
    monkeypatch.chdir(tmp_path)
    (tmp_path / "keep.txt").write_text("x")
    _one_line_exit(capsys, _writing_commands(flow, ".")[command], 2, ".")
    assert (tmp_path / "keep.txt").read_text() == "x"
    assert [p.name for p in tmp_path.iterdir()] == ["keep.txt"]


def test_a_read_only_file_system_is_one_line_exit_2_for_every_writing_command(flow, tmp_path):
    # A private mount namespace: the read-only tmpfs exists for this process tree only.
    ro = tmp_path / "ro"
    ro.mkdir()
    driver = tmp_path / "driver.py"
    commands = {name: [str(a) for a in args]
                for name, args in _writing_commands(flow, str(ro / "out")).items()}
    driver.write_text(
        "import contextlib, io, json, sys\n"
        "from spinal_hw.cli import main\n"
        f"commands = {commands!r}\n"
        "results = {}\n"
        "for name, args in commands.items():\n"
        "    err = io.StringIO()\n"
        "    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):\n"
        "        code = main(args)\n"
        "    results[name] = [code, err.getvalue()]\n"
        "print(json.dumps(results))\n")
    script = f"mount -t tmpfs -o ro,size=1m tmpfs {ro} && exec {sys.executable} {driver}"
    done = subprocess.run(["unshare", "--map-root-user", "--mount", "sh", "-c", script],
                          capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert done.returncode == 0, done.stderr
    results = json.loads(done.stdout.splitlines()[-1])
    assert set(results) == set(commands)
    for name, (code, err) in results.items():
        assert code == 2, (name, err)
        assert err.count("\n") == 1 and "Read-only file system" in err, (name, err)


#: Run in a private mount namespace (test below): each command writes into a tmpfs left
#: with ROOM bytes free (a filler file takes the rest), then the filler goes and whatever
#: the command left there is listed; then a few commands under a file-size limit.
_FULL_DISK_DRIVER = """
import contextlib, io, json, os, resource, shutil, sys
from spinal_hw.cli import main
full, big, cache = {full!r}, {big!r}, {cache!r}
commands, room, in_cache, limited = {commands!r}, {room!r}, {in_cache!r}, {limited!r}


def run(name, args):
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = main(args)
    return [code, err.getvalue()]


def use_cache(path):
    # None: run outside make, so the platform's cache directory.
    if path is None:
        os.environ.pop("SPINAL_HW_CACHE", None)
    else:
        os.environ["SPINAL_HW_CACHE"] = path


# The executor's worker processes import this script: they run none of it.
if __name__ == "__main__":
    results, sized = {{}}, {{}}
    os.environ.pop("SPINAL_GEN_CACHE", None)
    home = os.environ.get("SPINAL_HW_CACHE")
    for name, args in commands.items():
        os.makedirs(cache, exist_ok=True)
        # The caches of the commands that write one are on the full disk, the others' not.
        use_cache(cache if name in in_cache else home)
        st = os.statvfs(full)
        with open(os.path.join(full, "filler"), "wb") as f:
            f.write(bytes(st.f_bavail * st.f_frsize - room.get(name, 16384)))
        results[name] = run(name, args)
        os.remove(os.path.join(full, "filler"))
        results[name].append(sorted(os.path.relpath(os.path.join(d, n), full)
                                    for d, ds, fs in os.walk(full) for n in ds + fs))
        for entry in os.listdir(full):
            shutil.rmtree(os.path.join(full, entry))
    use_cache(home)
    resource.setrlimit(resource.RLIMIT_FSIZE, (1024, resource.RLIM_INFINITY))
    for name, args in limited.items():
        sized[name] = [*run(name, args), os.listdir(big)]
    print(json.dumps([results, sized]))
"""


def test_a_full_disk_and_a_file_size_limit_are_one_line_exit_2_and_leave_nothing(flow,
                                                                                  tmp_path):
    """Whatever the writer raised on a full disk (numpy's 'N requested and M written',
    torch's zip-writer RuntimeError, Python's ENOSPC, PyAV's), every writing command says
    'OUTPUT: No space left on device' in one line, exits 2, and the tmpfs holds nothing
    afterwards: no partial file, no hidden sibling, no folder made for the output. The
    caches on that disk (the generated design's, the synthesis scratch) are named too. Under
    a file-size limit (SIGXFSZ ignored, as Python does) the same is 'File too large'."""
    full, big = tmp_path / "full", tmp_path / "big"
    full.mkdir()
    big.mkdir()
    out, cache = full / "out", full / "cache"
    cfg = flow / "small.yaml"
    sample = ROOT / "spinal_hw" / "data" / "sample"
    commands = {**_writing_commands(flow, str(out)),
                "size": ["size", "--config", cfg, "--artifact", flow / "art",
                         "--latency-budget-ms", 1, "--sim", "none", "-o", out],
                "policy-latents": ["policy-latents", "--dataset", sample, "-o", out],
                "estimate": ["estimate", "--config", cfg, "--artifact", flow / "art",
                             "--families", "ice40", "--no-fmax", "--cache", cache],
                # Its synthesis cache on the full disk (its output is written as size's).
                "explore": ["explore", "--config", cfg, "--artifact", flow / "art",
                            "--latency-budget-ms", 1, "--top", 1, "--families", "ice40",
                            "--cache", cache, "-o", out],
                "verify": ["verify", "--artifact", flow / "art", "--sim", "icarus",
                           "--vectors", 1]}
    commands = {name: [str(a) for a in args] for name, args in commands.items()}
    # What each names: the output, or (written inside it) the artifact cosim writes there,
    # the cache entry of the generated design, the synthesis scratch of the cache.
    named = {"cosim": f"{out}/artifact", "verify": f"{cache}/gen/",
             "estimate": f"the synthesis cache {cache}:",
             "explore": f"the synthesis cache {cache}:"}
    limited = {name: [str(a) for a in _writing_commands(flow, str(big / "out"))[name]]
               for name in ("init", "latents", "quantize", "run")}
    driver = tmp_path / "driver.py"
    driver.write_text(_FULL_DISK_DRIVER.format(
        full=str(full), big=str(big), cache=str(cache), commands=commands,
        # latents -n 2 is one page: none left for it.
        room={"latents": 0}, in_cache=["verify"], limited=limited))
    # 8 MiB: room for each command's work before its output (cosim's artifact, train's
    # first checkpoint), filled but for ROOM bytes before each.
    script = f"mount -t tmpfs -o size=8m tmpfs {full} && exec {sys.executable} {driver}"
    done = subprocess.run(["unshare", "--map-root-user", "--mount", "sh", "-c", script],
                          capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert done.returncode == 0, done.stderr
    results, sized = json.loads(done.stdout.splitlines()[-1])
    assert set(results) == set(commands)
    for name, (code, err, left) in results.items():
        lines = err.splitlines()
        # record prints a line per episode recorded before it writes.
        assert len(lines) == 1 or name == "record", (name, err)
        assert code == 2, (name, err)
        assert lines[-1].startswith(f"spinal-hw {name}: error: {named.get(name, out)}"), \
            (name, err)
        assert ": No space left on device (" in lines[-1], (name, err)
        # The cache folder was there before; the rest is what the command left.
        assert left == ["cache"], (name, left)
    for name, (code, err, left) in sized.items():
        assert code == 2, (name, err)
        assert err.startswith(f"spinal-hw {name}: error: {big / 'out'}: File too large ("), \
            (name, err)
        assert err.count("\n") == 1 and left == [], (name, err, left)


def test_quantize_and_generate_keep_a_directory_and_a_file_they_did_not_write(flow, capsys,
                                                                              tmp_path):
    """The data-loss probe: `-o d` over someone's notes, `-o notes.txt` over a file."""
    notes = tmp_path / "d" / "notes.txt"
    notes.parent.mkdir()
    notes.write_text("x")
    plain = tmp_path / "plain.txt"
    plain.write_text("y")
    for command in (["quantize", flow / "ckpt.pt", "--config", flow / "small.yaml"],
                    ["generate", "--artifact", flow / "art"]):
        _one_line_exit(capsys, [*command, "-o", notes.parent], 2, "pass --force")
        _one_line_exit(capsys, [*command, "-o", plain], 2, "a file is never replaced")
        _one_line_exit(capsys, [*command, "-o", plain, "--force"], 2,
                       "a file is never replaced")
        assert notes.read_text() == "x" and plain.read_text() == "y"
        assert sorted(p.name for p in tmp_path.iterdir()) == ["d", "plain.txt"]
    # With --force the directory is the command's to replace.
    assert cli("quantize", flow / "ckpt.pt", "--config", flow / "small.yaml", "-o",
               notes.parent, "--force") == 0
    assert not notes.exists() and (notes.parent / "manifest.json").is_file()


def test_an_output_that_is_or_holds_an_input_is_refused_force_or_not(flow, capsys, tmp_path):
    """The data-loss probe of inputs: an output directory holding the checkpoint, config,
    latents or artifact being read, or an output file that is the input, is refused before
    anything runs, and --force does not change that."""
    import shutil

    art = tmp_path / "art"
    shutil.copytree(flow / "art", art)
    for name in ("ckpt.pt", "small.yaml", "x.npy"):
        shutil.copy(flow / name, art / name)
    cfg, ckpt, x = art / "small.yaml", art / "ckpt.pt", art / "x.npy"
    before = sorted(p.name for p in art.iterdir())
    cases = [["quantize", ckpt, "--config", flow / "small.yaml", "-o", art],
             ["quantize", flow / "ckpt.pt", "--config", cfg, "-o", art],
             ["quantize", flow / "ckpt.pt", "--config", flow / "small.yaml", "--calib", x,
              "-o", art],
             ["generate", "--artifact", art, "-o", art],
             ["generate", "--artifact", flow / "art", "--config", cfg, "-o", art],
             ["size", "--config", cfg, "--latency-budget-ms", 1, "--sim", "none", "-o", art],
             ["init", "--config", cfg, "-o", cfg],
             ["latents", "--config", cfg, "-o", cfg],
             ["run", "--artifact", flow / "art", "--backend", "golden", "--latents", x, "-o",
              x]]
    for args in cases:
        for force in ([], ["--force"]):
            _one_line_exit(capsys, [*args, *force], 2, "is or holds the input")
            assert sorted(p.name for p in art.iterdir()) == before, args
    assert (cfg.read_bytes() == (flow / "small.yaml").read_bytes()
            and x.read_bytes() == (flow / "x.npy").read_bytes())


def test_an_output_inside_an_input_artifact_is_refused(flow, capsys, tmp_path):
    """An artifact is sealed (its manifest lists every file): `generate --artifact art -o
    art/rtl` exited 0 and left an artifact that every later command refused."""
    import shutil

    art = tmp_path / "art"
    shutil.copytree(flow / "art", art)
    before = sorted(str(p.relative_to(art)) for p in art.rglob("*"))
    cases = [["generate", "--artifact", art, "-o", art / "rtl"],
             ["run", "--artifact", art, "--backend", "golden", "--latents", flow / "x.npy",
              "-o", art / "r.npz"],
             ["size", "--config", flow / "small.yaml", "--artifact", art,
              "--latency-budget-ms", 1, "--sim", "none", "-o", art / "sz"],
             ["verify", "--artifact", art, "--sim", "amaranth", "--vectors", 1, "--waves",
              art / "mem" / "w.vcd"],
             ["cosim", "--artifact", art, "--backend", "golden", "--episodes", 0,
              "--max-steps", 1, "-o", art / "co"]]
    for args in cases:
        _one_line_exit(capsys, args, 2, "is inside the artifact")
        assert sorted(str(p.relative_to(art)) for p in art.rglob("*")) == before, args
    assert cli("run", "--artifact", art, "--backend", "golden", "--latents", flow / "x.npy",
               "-o", tmp_path / "r.npz") == 0


def _dead_pid() -> int:
    child = subprocess.Popen(["true"])
    child.wait()
    return child.pid


@pytest.mark.parametrize("command", ["quantize", "record", "train"])
def test_the_litter_of_a_killed_run_is_removed_by_the_next(flow, tmp_path, capsys, command):
    out = tmp_path / "out"
    pid = _dead_pid()
    litter = tmp_path / f".out.tmp-{pid}"
    litter.mkdir()
    (litter / "half.npy").write_bytes(b"\x93NUMPY" + b"\0" * 1000)
    assert cli(*_writing_commands(flow, str(out))[command]) == 0
    capsys.readouterr()
    assert not litter.exists()
    assert [p.name for p in tmp_path.iterdir()] == ["out"]


def test_lockstep_of_a_design_against_itself_is_exit_0_with_what_it_covered(capsys):
    compact = ROOT / "rtl" / "compact"
    assert cli("lockstep", compact, compact, "--cycles", "30000", "--reset-every", "8192",
               "--json") == 0
    out = json.loads(capsys.readouterr().out)
    assert out["equal"] and out["cycles"] == 30000 and out["inferences"] > 0
    assert out["mismatch_cycle"] is None and out["mismatched"] == []


def test_lockstep_that_parts_is_exit_1_naming_the_outputs(capsys, monkeypatch):
    import sim.equivalence
    from sim.equivalence import LockstepResult

    parted = LockstepResult(cycles=812, inferences=0, actions=0, resets=0, mismatch_cycle=812,
                            mismatched=("accumulates", "weight_reads"))
    monkeypatch.setattr(sim.equivalence, "lockstep", lambda *a, **k: parted)
    assert cli("lockstep", "a", "b") == 1
    out = capsys.readouterr().out
    assert "mismatch_cycle: 812" in out and "['accumulates', 'weight_reads']" in out


@pytest.mark.parametrize("args, message", [
    (["lockstep", "rtl/compact", "."],
     "spinal_accel.json: missing, so . holds no generated design"),
    (["lockstep", "rtl/compact", "rtl/compact", "--reset-every", "48"],
     "argument --reset-every: expected a power of two of at least 2, not '48'"),
    (["lockstep", "rtl/compact", "rtl/compact", "--cycles", "0"],
     "argument --cycles: must be >= 1, not 0"),
])
def test_lockstep_bad_input_is_one_line_and_exit_2(args, message, capsys, monkeypatch):
    monkeypatch.chdir(ROOT)
    try:
        code = cli(*args)
    except SystemExit as done:
        code = done.code
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and message in err, err


@pytest.mark.parametrize("command", ["init", "init --policy", "latents", "policy-latents"])
def test_an_existing_checkpoint_or_array_is_replaced_only_with_force(flow, capsys, tmp_path,
                                                                    command):
    """The data-loss probe of file outputs: `init --policy -o p.pt` over a trained policy
    (any torch checkpoint), `latents`/`policy-latents -o x.npy` over any array, exited 0 and
    replaced it. Neither format records what wrote it, so an existing file needs --force."""
    name, *extra = command.split()
    out = tmp_path / ("p.pt" if name == "init" else "x.npy")
    if name == "init":
        torch.save({"action_model.model.trained": torch.ones(3)}, out)
        args = ["init", "--config", flow / "small.yaml", *extra, "-o", out]
    elif name == "latents":
        np.save(out, np.arange(5.0))
        args = ["latents", "--config", flow / "small.yaml", "-n", 2, "-o", out]
    else:
        np.save(out, np.arange(5.0))
        args = ["policy-latents", "--episodes", 0, "-o", out]
    before = out.read_bytes()
    _one_line_exit(capsys, args, 2, f"{out}: exists")
    assert out.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == [out.name]
    if name != "policy-latents":  # replaying a policy is slow; the check is the same
        assert cli(*args, "--force") == 0
        assert out.read_bytes() != before


def test_verify_a_bit_serial_design_on_verilator(tmp_path, capsys):
    # --config's array section turns the PEs bit-serial; the report's cycles are the
    # bit-serial cycle model's, not the multiplying design's.
    from quantize.artifact import save_artifact
    from quantize.golden import GoldenModel
    from sim.verify import synthetic_words
    from spinal_hw.config import ArrayConfig, NetworkConfig
    from spinal_hw.cycle_model import expected_counters
    from spinal_hw.params import HardwareParams

    from .conftest import quantised

    net = NetworkConfig(d_in=3, hidden=4, blocks=2, integrator=3, d_out=2, timesteps=2,
                        residual=True)
    _, artifact = quantised(net, 0)
    save_artifact(artifact, tmp_path / "art")
    cfg = tmp_path / "bs.yaml"
    cfg.write_text("array:\n  columns: 2\n  pe: bit_serial\n")
    capsys.readouterr()
    assert cli("verify", "--artifact", tmp_path / "art", "--sim", "verilator", "--config", cfg,
               "--vectors", 3, "--seed", 4, "--json") == 0
    report = json.loads(capsys.readouterr().out)
    assert report["bit_exact"] and report["cycle_model_exact"] and report["vectors"] == 3
    ref = GoldenModel(artifact)(synthetic_words(artifact, 3, 4))
    cycles = {pe: expected_counters(HardwareParams.from_artifact(
        artifact, ArrayConfig(columns=2, pe=pe)), ref)["cycles"] for pe in ("multiply",
                                                                            "bit_serial")}
    assert report["cycles_min"] == cycles["bit_serial"].min()
    assert report["cycles_max"] == cycles["bit_serial"].max() > cycles["multiply"].max()


@pytest.fixture(scope="module")
def named_designs(tmp_path_factory):
    """One tiny network (3 -> 4 -> 2 -> 2, two steps) generated twice, with --name foo and
    --name bar: the same circuit under other module names."""
    from quantize.artifact import save_artifact
    from spinal_hw.config import NetworkConfig

    from .conftest import quantised

    d = tmp_path_factory.mktemp("named")
    net = NetworkConfig(d_in=3, hidden=4, blocks=1, integrator=2, d_out=2, timesteps=2)
    _, artifact = quantised(net, 2)
    save_artifact(artifact, d / "art")
    for name in ("foo", "bar"):
        assert cli("generate", "--artifact", d / "art", "--name", name, "-o", d / name) == 0
    return d


def test_lockstep_of_designs_generated_with_other_names_is_exit_0_and_equal(named_designs,
                                                                            capsys):
    """`generate --name foo` and `--name bar` of one artifact (tops foo_accel, bar_accel):
    lockstep refused the pair because their tops differ, though it renames each side
    anyway. Each side's top is renamed to one name now, and the pair runs equal."""
    d = named_designs
    assert json.loads((d / "bar" / "bar_accel.json").read_text())["top"] == "bar_accel"
    capsys.readouterr()
    assert cli("lockstep", d / "foo", d / "bar", "--cycles", 3000, "--reset-every", 512,
               "--json") == 0
    out = json.loads(capsys.readouterr().out)
    assert out["equal"] and out["cycles"] == 3000 and out["inferences"] > 0
    assert out["mismatch_cycle"] is None and out["mismatched"] == []


def test_a_verilog_build_error_in_lockstep_names_the_users_file(named_designs, tmp_path,
                                                                capsys):
    """A generated folder whose .v was damaged into invalid Verilog: the Verilator error
    named the renamed scratch copy (gate_<top>.v) in a temporary directory already
    deleted. It names the user's file and line now, in one line, exit 2."""
    import shutil

    damaged = tmp_path / "damaged"
    shutil.copytree(named_designs / "foo", damaged)
    verilog = damaged / "foo_accel.v"
    lines = verilog.read_text().splitlines(keepends=True)
    at = next(i for i, line in enumerate(lines) if line.startswith("module ")) + 1
    lines.insert(at, "  this is not verilog @@;\n")
    verilog.write_text("".join(lines))
    capsys.readouterr()
    assert cli("lockstep", named_designs / "foo", damaged, "--cycles", 10) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    assert f"{verilog}:{at + 1}:" in err, err
    assert "spinal-lockstep-" not in err and "gate_foo_accel.v" not in err, err


@pytest.mark.parametrize("argv", [["latents", "--config", "compact", "-n", "2"],
                                  ["cache", "--json"]])
def test_a_reader_that_closes_stdout_early_ends_the_command_quietly(argv, tmp_path):
    # `spinal-hw ... | head`: the status a shell gives SIGPIPE, no message, outputs written
    read, write = os.pipe()
    os.close(read)
    out = tmp_path / "x.npy"
    extra = ["-o", str(out)] if argv[0] == "latents" else []
    env = {**os.environ, "SPINAL_HW_CACHE": str(tmp_path / "caches")}
    try:
        proc = subprocess.run([sys.executable, "-m", "spinal_hw.cli", *argv, *extra],
                              stdout=write, stderr=subprocess.PIPE, env=env, timeout=120,
                              check=False)
    finally:
        os.close(write)
    assert (proc.returncode, proc.stderr) == (141, b"")
    if extra:
        assert np.load(out).shape[0] == 2
