"""The cocotb runner layer (sim/runner.py), proven on an Amaranth stream accumulator.

The Verilator build (about 8 s of C++) is made once, with VCD tracing compiled in, in the
shared cache (``build/sim``) and used by every Verilator test here, so that a second run
of the suite, or a second xdist worker, reuses it. Tests that count rebuilds use a fresh
cache of their own.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from sim import axi_backend, compiled, runner
from sim.tests_cocotb.proof_design import TOPLEVEL, write_verilog
from spinal_hw.errors import SimulatorError

PROOF = "sim.tests_cocotb.proof_accumulator"
HANG = "sim.tests_cocotb.hang_forever"
VALUES = [5, -3, 127, -128, 40, 1]
GAPS = [0, 2, 0, 1, 3, 0]


@pytest.fixture(scope="session")
def accumulator_v(tmp_path_factory) -> Path:
    return write_verilog(tmp_path_factory.mktemp("proof") / "accumulator.v")


@pytest.fixture(scope="session")
def icarus_build(accumulator_v) -> runner.Build:
    return runner.build([accumulator_v], TOPLEVEL, simulator="icarus", waves="vcd")


@pytest.fixture(scope="session")
def verilator_build(accumulator_v) -> runner.Build:
    return runner.build([accumulator_v], TOPLEVEL, simulator="verilator", waves="vcd",
                        timeout_s=300)


@pytest.fixture
def built(request, icarus_build, verilator_build) -> runner.Build:
    return {"icarus": icarus_build, "verilator": verilator_build}[request.param]


@pytest.mark.parametrize("built", ["icarus", "verilator"], indirect=True)
def test_accumulator_sums_the_stream_on_each_simulator(built, tmp_path):
    result = runner.simulate(built, PROOF, test_params={"values": VALUES, "gaps": GAPS},
                             test_dir=tmp_path, timeout_s=60)
    assert result.passed, result.summary()
    [case] = result.tests
    assert (case.name, case.module, case.outcome) == ("accumulates_stream", PROOF, "passed")
    # At least one 10 ns cycle per beat and per idle gap: the beats went through the design.
    assert case.sim_time_ns >= 10 * (len(VALUES) + sum(GAPS))
    assert json.loads((tmp_path / "params.json").read_text())["values"] == VALUES
    assert result.waves is None and result.check() is result


def test_failed_cocotb_assertion_is_reported_with_its_message(icarus_build):
    result = runner.simulate(icarus_build, PROOF,
                             test_params={"values": [1, 2, 3], "expect_offset": 1})
    assert not result.passed
    [case] = result.failures
    assert case.outcome == "failed"
    # cocotb rewrites asserts as pytest does: our message, then the compared values.
    assert case.message.splitlines()[0] == "sum 6 != expected 7"
    assert "AssertionError" in case.traceback
    with pytest.raises(AssertionError, match=r"accumulates_stream: sum 6 != expected 7"):
        result.check()


def test_plain_python_caller_gets_results_not_an_exit(accumulator_v, icarus_build, tmp_path):
    # cocotb's Runner.test() raises or exits only under pytest; outside it, a failing bench
    # must still come back as results. Run from a plain interpreter, with no pytest variables.
    script = (
        "import json, sys\n"
        "from sim import runner\n"
        f"r = runner.run([{str(accumulator_v)!r}], {TOPLEVEL!r}, {PROOF!r}, "
        f"test_params={{'values': [4], 'expect_offset': 1}}, cache_dir={str(tmp_path)!r})\n"
        "print(json.dumps([r.passed, r.tests[0].message.splitlines()[0]]))\n"
    )
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTEST")}
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          env=env, timeout=60, check=False)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout.splitlines()[-1]) == [False, "sum 4 != expected 5"]


def test_same_sources_and_parameters_reuse_the_build(accumulator_v, tmp_path):
    first = runner.build([accumulator_v], TOPLEVEL, cache_dir=tmp_path)
    assert first.rebuilt
    stamp, vvp = first.build_dir / runner.STAMP, first.build_dir / "sim.vvp"
    mtimes = (stamp.stat().st_mtime_ns, vvp.stat().st_mtime_ns)
    # The same content at another path: the key is the content, not where it lives.
    copy = tmp_path / "elsewhere" / "accumulator.v"
    copy.parent.mkdir()
    copy.write_bytes(accumulator_v.read_bytes())
    second = runner.build([copy], TOPLEVEL, cache_dir=tmp_path)
    assert not second.rebuilt
    assert second.build_dir == first.build_dir
    assert (stamp.stat().st_mtime_ns, vvp.stat().st_mtime_ns) == mtimes
    assert runner.simulate(second, PROOF, test_params={"values": [7, 8]}).passed


def test_changed_source_or_parameter_gets_its_own_build(accumulator_v, tmp_path):
    base = runner.build([accumulator_v], TOPLEVEL, cache_dir=tmp_path)
    edited = tmp_path / "accumulator.v"
    edited.write_text(accumulator_v.read_text() + "\n// edited\n")
    by_content = runner.build([edited], TOPLEVEL, cache_dir=tmp_path)
    by_define = runner.build([accumulator_v], TOPLEVEL, cache_dir=tmp_path,
                             defines={"UNUSED_FLAG": 1})
    assert by_content.rebuilt and by_define.rebuilt
    assert len({base.build_dir, by_content.build_dir, by_define.build_dir}) == 3


def test_a_verilator_build_keeps_only_what_its_runs_need(accumulator_v, tmp_path):
    # The generated C++, objects and precompiled headers were 147 MB a build of the
    # accelerator; cocotb runs the executable alone.
    built = runner.build([accumulator_v], TOPLEVEL, simulator="verilator", cache_dir=tmp_path,
                         timeout_s=300)
    kept = sorted([TOPLEVEL, "build.log", "build_spec.json", runner.STAMP])
    assert sorted(p.name for p in built.build_dir.iterdir()) == kept
    assert runner.simulate(built, PROOF, test_params={"values": VALUES, "gaps": GAPS},
                           test_dir=tmp_path / "run", timeout_s=60).passed
    # a build stamped with its leftovers (made before they were removed) loses them on reuse
    (built.build_dir / "Vtop__pch.h.fast.gch").write_bytes(b"\0" * 4096)
    (built.build_dir / "obj").mkdir()
    again = runner.build([accumulator_v], TOPLEVEL, simulator="verilator", cache_dir=tmp_path)
    assert not again.rebuilt
    assert sorted(p.name for p in built.build_dir.iterdir()) == kept


def test_an_edited_header_beside_the_cpp_main_rebuilds_the_executable(accumulator_v, tmp_path):
    # Both compiled benches include sim/bench_model.h, which includes sim/socket_loop.h: an
    # edit to either must give a new build, never the executable compiled from the old
    # header (its cache key held only the main).
    assert compiled.MAIN.parent == axi_backend.AXI_MAIN.parent
    for main in (compiled.MAIN, axi_backend.AXI_MAIN):
        assert '#include "bench_model.h"' in main.read_text()
    shared = compiled.MAIN.parent
    assert '#include "socket_loop.h"' in (shared / "bench_model.h").read_text()
    assert (shared / "socket_loop.h").is_file()
    bench = tmp_path / "bench"
    bench.mkdir()
    main = bench / "main.cpp"
    main.write_text('#include "answer.h"\nint main() { return kAnswer; }\n')
    header = bench / "answer.h"

    def build_with(answer: int) -> runner.Build:
        header.write_text(f"constexpr int kAnswer = {answer};\n")
        return compiled.build_executable([accumulator_v], main, TOPLEVEL, kind="header-test",
                                         label="header test", optimize=False,
                                         cache_dir=tmp_path / "cache", timeout_s=300)

    first = build_with(3)
    assert first.rebuilt and not build_with(3).rebuilt
    edited = build_with(5)
    assert edited.rebuilt and edited.build_dir != first.build_dir
    # The executable is the header's: the compile found it beside the main, with no -I.
    assert subprocess.run([edited.build_dir / compiled.EXE], check=False).returncode == 5
    # and it is all the build keeps, with its log and stamp
    assert sorted(p.name for p in edited.build_dir.iterdir()) == sorted(
        [compiled.EXE, "build.log", runner.STAMP])


def _processes_in(directory: Path) -> list[int]:
    """Live processes whose working directory is ``directory`` (the simulator runs there)."""
    pids = []
    for proc in Path("/proc").iterdir():
        if proc.name.isdigit():
            try:
                state = (proc / "stat").read_text().rsplit(")", 1)[1].split()[0]
                if state != "Z" and Path(os.readlink(proc / "cwd")) == directory:
                    pids.append(int(proc.name))
            except (OSError, IndexError):
                continue
    return pids


def test_hung_bench_raises_simulator_error_at_the_timeout(icarus_build, tmp_path, monkeypatch):
    # Events, not a wall-clock window: the kill of the process group must come once the
    # timeout has run out (never before), while the hung simulation is still running (so the
    # timeout, not the bench, ended it), and the call must then return with the error. The
    # generous wait below only turns a hang into a failure; it measures nothing.
    killed = []
    kill_group = runner._kill_group

    def recording_kill(proc):
        killed.append({"after_s": time.monotonic() - start, "running": proc.poll() is None})
        kill_group(proc)

    monkeypatch.setattr(runner, "_kill_group", recording_kill)
    returned = threading.Event()
    outcome = {}

    def call():
        try:
            runner.simulate(icarus_build, HANG, test_dir=tmp_path, timeout_s=3)
        except BaseException as err:  # handed to the test thread below
            outcome["error"] = err
        finally:
            returned.set()

    start = time.monotonic()
    threading.Thread(target=call, name="hung-bench", daemon=True).start()
    assert returned.wait(300), "the hung bench was never killed"
    assert killed == [{"after_s": killed[0]["after_s"], "running": True}]
    assert killed[0]["after_s"] >= 3
    error = outcome.get("error")
    assert isinstance(error, SimulatorError), error
    message = str(error)
    assert "\n" not in message
    assert message.startswith(f"icarus simulation of {HANG} on {TOPLEVEL}: simulation ran "
                              "past the 3 s wall-clock timeout and was killed")
    assert str(tmp_path / "sim.log") in message
    assert _processes_in(tmp_path.resolve()) == []


def test_timeout_covers_build_and_simulation_together(accumulator_v, tmp_path):
    with pytest.raises(SimulatorError, match=r"ran past the 2 s wall-clock timeout"):
        runner.run([accumulator_v], TOPLEVEL, HANG, cache_dir=tmp_path, timeout_s=2)


@pytest.mark.parametrize(("simulator", "message"), [
    ("icarus", "iverilog not found: run `make setup` (Debian package iverilog)"),
    ("verilator", "make not found (needed by Verilator builds): run `make setup` or "
                  "`apt-get install make`"),
])
def test_missing_simulator_is_a_one_line_error(accumulator_v, tmp_path, monkeypatch,
                                               simulator, message):
    empty = tmp_path / "empty"
    empty.mkdir()
    monkeypatch.setenv("PATH", str(empty))
    with pytest.raises(SimulatorError) as info:
        runner.run([accumulator_v], TOPLEVEL, PROOF, simulator=simulator, cache_dir=tmp_path,
                   test_params={"values": [1]})
    assert str(info.value) == message


@pytest.mark.parametrize("built", ["icarus", "verilator"], indirect=True)
def test_waveform_is_written_to_the_requested_path(built, tmp_path):
    waves = tmp_path / "waves" / f"{built.simulator}.vcd"
    result = runner.simulate(built, PROOF, test_params={"values": [3, -1]}, waves=waves)
    assert result.passed, result.summary()
    assert result.waves == waves
    text = waves.read_text()
    assert text.startswith("$") and "$enddefinitions" in text
    assert "data__payload" in text and "done" in text


def test_icarus_writes_fst_when_the_path_says_so(icarus_build, tmp_path):
    waves = tmp_path / "run.fst"
    result = runner.simulate(icarus_build, PROOF, test_params={"values": [2]}, waves=waves)
    assert result.waves == waves
    assert not waves.read_bytes().startswith(b"$")  # binary FST, not VCD text


def test_waveform_needs_a_build_with_tracing(accumulator_v, verilator_build, tmp_path):
    plain = runner.build([accumulator_v], TOPLEVEL, cache_dir=tmp_path)
    with pytest.raises(ValueError, match=r"cannot write vcd waveforms: build it with"):
        runner.simulate(plain, PROOF, waves=tmp_path / "w.vcd")
    with pytest.raises(ValueError, match=r"cannot write fst waveforms"):
        runner.simulate(verilator_build, PROOF, waves=tmp_path / "w.fst")
    with pytest.raises(ValueError, match=r"must end in .vcd or .fst"):
        runner.simulate(verilator_build, PROOF, waves=tmp_path / "w.lxt")


def test_compile_error_names_the_first_error_and_the_log(tmp_path):
    broken = tmp_path / "broken.v"
    broken.write_text("module broken(input clk);\n  wire x = ;\nendmodule\n")
    with pytest.raises(SimulatorError) as info:
        runner.build([broken], "broken", cache_dir=tmp_path)
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith("icarus build of broken failed (exit 1): ")
    assert "broken.v:2" in message and "build.log" in message
    # The failed build left no stamp, so the next call compiles again rather than reusing it.
    broken.write_text("module broken(input clk);\nendmodule\n")
    assert runner.build([broken], "broken", cache_dir=tmp_path).rebuilt


def test_parse_results_reads_skips_and_errors(tmp_path):
    xml = tmp_path / "results.xml"
    xml.write_text(
        '<testsuites name="cocotb tests"><testsuite name="m" tests="3">'
        '<testcase name="a" classname="m" time="0.5"><properties>'
        '<property name="sim_time_duration" value="120.0"/></properties></testcase>'
        '<testcase name="b" classname="m" time="0"><skipped message="Test was skipped"/>'
        '</testcase>'
        '<testcase name="c" classname="m" time="0"><error message="Test initialization '
        'failed"/></testcase></testsuite></testsuites>')
    a, b, c = runner.parse_results(xml)
    assert (a.outcome, a.sim_time_ns, a.wall_time_s, a.message) == ("passed", 120.0, 0.5, None)
    assert (b.outcome, b.message, b.passed) == ("skipped", "Test was skipped", False)
    assert (c.outcome, c.message) == ("error", "Test initialization failed")


_OUT_OF_ROOM = """
import resource, signal, sys
from pathlib import Path
from sim import runner
from sim.tests_cocotb.proof_design import TOPLEVEL, write_verilog
tmp = Path(sys.argv[1])
source = write_verilog(tmp / "acc.v")
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
resource.setrlimit(resource.RLIMIT_FSIZE, (4096, resource.RLIM_INFINITY))
try:
    runner.build([source], TOPLEVEL, simulator="icarus", cache_dir=tmp / "cache")
except Exception as err:
    print(type(err).__name__, err)
"""


def test_a_build_that_runs_out_of_room_names_its_cache_entry_and_removes_it(tmp_path):
    """iverilog stops at the file-size limit with a bare exit status and an empty log; the
    build is then a NoRoomError naming the entry, and the unfinished entry is gone."""
    done = subprocess.run([sys.executable, "-c", _OUT_OF_ROOM, str(tmp_path)],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    kind, _, message = done.stdout.strip().partition(" ")
    entries = list((tmp_path / "cache").glob("icarus-*"))
    assert kind == "NoRoomError" and entries == [], (done.stdout, entries)
    assert message.startswith(f"icarus build of {TOPLEVEL}: {tmp_path / 'cache'}/icarus-")
    assert ": File too large (" in message and message.endswith(
        "the unfinished entry is removed")


def test_a_failed_build_with_room_left_stays_a_simulator_error(tmp_path):
    log = tmp_path / "build.log"
    log.write_text("%Error: x.v:3: syntax error\n")
    err = runner.build_failed("icarus build of top", 1, log, tmp_path)
    assert isinstance(err, SimulatorError)
    assert str(err) == (f"icarus build of top failed (exit 1): %Error: x.v:3: syntax error "
                        f"(log: {log})")
    assert log.is_file()
