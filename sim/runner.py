"""Build Verilog with Icarus or Verilator and run cocotb test modules on it.

A small, typed layer over :func:`cocotb_tools.runner.get_runner` that the accelerator's
benches share::

    from sim.runner import run

    result = run(["build/pe_array.v"], "pe_array", "sim.tests_cocotb.bench_pe",
                 simulator="verilator", test_params={"vectors": "vectors.npz"},
                 waves="out/pe.vcd", timeout_s=120)
    result.check()          # AssertionError naming each failed cocotb test, if any

What it adds to cocotb's runner:

* **Cached builds.** :func:`build` keys its build directory by a content hash of the
  sources (and include files), the toplevel, HDL parameters, defines, build arguments,
  timescale, waveform support and the simulator and cocotb versions, under
  ``build/sim/`` by default (``$SPINAL_SIM_CACHE`` or ``cache_dir`` to move it). A build
  that finished writes ``spinal_build.json``; later calls with the same key reuse it without
  invoking the simulator's compiler. Concurrent processes (pytest-xdist) serialise on a file
  lock per key, so one builds and the others reuse. A Verilator build keeps only its
  executable, log and stamp (:func:`keep_only`): the generated C++, objects and precompiled
  headers took 147 MB for the compact design. ``spinal-hw cache`` shows and cleans the cache
  (:mod:`spinal_hw.cache`), sparing a build whose lock another process holds.
* **A wall-clock timeout.** Build and simulation run in a child process in their own
  process group; past ``timeout_s`` the group is killed and :class:`SimulatorError` says
  which phase and where the log is. A cocotb test that waits forever therefore fails the
  bench instead of hanging it.
* **The same behaviour under pytest and plain Python.** cocotb's ``Runner.test`` checks
  results and calls ``sys.exit`` only under pytest (it reads ``PYTEST_CURRENT_TEST``); the
  child runs without that variable and this module parses the results XML itself, always.
* **Test parameters through a JSON file.** ``test_params`` is written to
  ``<test_dir>/params.json`` and its path passed in the environment variable
  ``SPINAL_SIM_PARAMS``; a cocotb module reads it with :func:`load_params`. A file rather
  than one variable per value, so that nested lists and dicts keep their types; put bulk data
  (weights, spike trains, expected outputs) in files and pass their absolute paths (the
  simulation runs in its own directory, so relative ``$readmemh`` paths would not resolve).
* **Waveforms to a named path**: ``.vcd`` or ``.fst`` on either simulator. Verilator's FST
  writer compiles against lz4 and zlib, so FST there needs the Debian packages
  ``liblz4-dev`` and ``zlib1g-dev`` (checked before building, with a one-line error); VCD
  needs nothing beyond the base toolchain.

Keep Python out of the per-cycle loop. cocotb drives the simulator through VPI, and every
``await RisingEdge(clk)`` in Python costs a round trip: measured here, a 16-bit LIF neuron
runs at 19 k cycles/s under cocotb + Icarus and 52 k under cocotb + Verilator, against 5.5 M
for a plain Verilator testbench. A bench should load its inputs into the design (``$readmemh``
memories, a preloaded FIFO, a stimulus ROM in a wrapper), start it, let the simulator run
until a done flag (``await RisingEdge(dut.done)`` or ``ClockCycles``) and read the results
back once, rather than poke a port every cycle from Python.
"""

from __future__ import annotations

import contextlib
import contextvars
import errno
import fcntl
import hashlib
import importlib.metadata
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal
from xml.etree import ElementTree

from sim import tools
from spinal_hw.cache import touch
from spinal_hw.errors import SimulatorError
from spinal_hw.fsutil import NoRoomError, no_room_at
from spinal_hw.paths import CACHES, cache_dir

__all__ = ["Build", "Running", "SimResult", "TestResult", "build", "default_cache_dir", "launch",
           "load_params", "parse_results", "run", "simulate"]

PathLike = str | os.PathLike[str]
WaveFormat = Literal["vcd", "fst"]

PARAMS_ENV = "SPINAL_SIM_PARAMS"
CACHE_ENV = CACHES["sim"].env
STAMP = "spinal_build.json"
DEFAULT_TIMESCALE = ("1ns", "1ps")
DEFAULT_TIMEOUT_S = 600.0
_KEY_SCHEMA = 1
_HDL_SUFFIXES = (".v", ".sv", ".vh", ".svh")
# Amaranth's Verilog trips Verilator's WIDTH and UNUSED lints, which are fatal by default.
_VERILATOR_ARGS = ("-Wno-fatal",)
_KILL_GRACE_S = 2.0


@dataclass(frozen=True)
class Build:
    """A finished build, reusable by any number of :func:`simulate` calls.

    Attributes
    ----------
    simulator : {"icarus", "verilator"}
    toplevel : str
        The HDL toplevel module.
    build_dir : Path
        The cached build directory (its name ends in the first 16 hex digits of ``key``).
    key : str
        SHA-256 of everything the build depends on.
    waves : {"vcd", "fst"} or None
        Waveform support compiled in (Icarus dumps either format from one build).
    rebuilt : bool
        Whether this call compiled it (False: reused from the cache).
    timescale : tuple of str
    """

    simulator: tools.Simulator
    toplevel: str
    build_dir: Path
    key: str
    waves: WaveFormat | None
    rebuilt: bool
    timescale: tuple[str, str]


@dataclass(frozen=True)
class TestResult:
    """The outcome of one cocotb test, from the results XML.

    Attributes
    ----------
    name : str
        The test function's name.
    module : str
        The cocotb test module.
    outcome : {"passed", "failed", "skipped", "error"}
    message : str or None
        The failure or skip message (e.g. ``str`` of the AssertionError).
    traceback : str or None
        The failure's formatted traceback, when cocotb recorded one.
    wall_time_s : float
    sim_time_ns : float or None
    """

    __test__ = False  # not a pytest test class, whatever its name

    name: str
    module: str
    outcome: str
    message: str | None
    traceback: str | None
    wall_time_s: float
    sim_time_ns: float | None

    @property
    def passed(self) -> bool:
        """True for a passed test (a skipped one is not a pass)."""
        return self.outcome == "passed"


@dataclass(frozen=True)
class SimResult:
    """The outcome of one :func:`simulate` call.

    Attributes
    ----------
    build : Build
    test_module : str
    tests : tuple of TestResult
        In the order cocotb ran them.
    results_xml : Path
    log : Path
        Everything the simulator and cocotb printed.
    test_dir : Path
        Where the simulation ran (``params.json``, ``results.xml``, the log).
    waves : Path or None
        The waveform file, when one was asked for.
    exit_code : int
        The simulator's exit status (non-zero with results present is reported by ``passed``).
    """

    build: Build
    test_module: str
    tests: tuple[TestResult, ...]
    results_xml: Path
    log: Path
    test_dir: Path
    waves: Path | None
    exit_code: int

    @property
    def passed(self) -> bool:
        """True when at least one test ran, none failed, and the simulator exited cleanly."""
        return bool(self.tests) and self.exit_code == 0 and all(
            t.outcome in ("passed", "skipped") for t in self.tests)

    @property
    def failures(self) -> tuple[TestResult, ...]:
        """The tests that failed or errored."""
        return tuple(t for t in self.tests if t.outcome in ("failed", "error"))

    def summary(self) -> str:
        """One line per test, then the build and the log, for printing from plain Python."""
        lines = [f"{t.outcome:7s} {t.module}.{t.name}" + (f": {t.message}" if t.message else "")
                 for t in self.tests]
        state = "rebuilt" if self.build.rebuilt else "cached"
        return "\n".join([*lines, f"build: {self.build.build_dir} ({state})",
                          f"log:   {self.log}"])

    def check(self) -> SimResult:
        """Raise if anything failed, for use in a pytest test.

        Returns
        -------
        SimResult
            ``self``, so that ``run(...).check()`` chains.

        Raises
        ------
        AssertionError
            Naming each failed test and its message, and the log.
        """
        if self.passed:
            return self
        if self.failures:
            what = "; ".join(f"{t.name}: {t.message or t.outcome}" for t in self.failures)
        elif not self.tests:
            what = "no cocotb test ran"
        else:
            what = f"simulator exited with status {self.exit_code}"
        raise AssertionError(f"{self.build.simulator} {self.test_module}: {what} "
                             f"(log: {self.log})")


def load_params() -> dict[str, Any]:
    """The ``test_params`` of the running :func:`simulate` call, inside a cocotb test module.

    Returns
    -------
    dict
        The decoded ``params.json``; empty when the module runs without parameters.
    """
    path = os.environ.get(PARAMS_ENV)
    if not path:
        return {}
    return json.loads(Path(path).read_text())


#: What moves the simulator's build cache, for an error that says it is full.
_MOVE_CACHE = f"${CACHE_ENV} (or all caches, $SPINAL_HW_CACHE)"


def default_cache_dir() -> Path:
    """``$SPINAL_SIM_CACHE``, else ``sim`` in the tool's cache (:func:`spinal_hw.paths.cache_dir`:
    ``$SPINAL_HW_CACHE``, ``build/`` under ``make test``)."""
    return cache_dir("sim")


def _sha256_file(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _include_digest(includes: Sequence[Path]) -> list[list[str]]:
    # Only the HDL files in an include directory can change a build; hashing everything in it
    # would rebuild on every unrelated file written next to the sources.
    out: list[list[str]] = []
    for inc in includes:
        for path in sorted(inc.rglob("*")):
            if path.is_file() and path.suffix in _HDL_SUFFIXES:
                out.append([str(path.relative_to(inc)), _sha256_file(path)])
    return out


def _build_key(simulator: str, version: str, toplevel: str, sources: Sequence[Path],
               includes: Sequence[Path], parameters: Mapping[str, object],
               defines: Mapping[str, object], build_args: Sequence[str],
               timescale: tuple[str, str], waves: WaveFormat | None) -> tuple[str, dict]:
    spec = {
        "schema": _KEY_SCHEMA,
        "simulator": simulator,
        "simulator_version": version,
        # The cocotb version matters: Verilator links cocotb's VPI library into the binary.
        "cocotb": importlib.metadata.version("cocotb"),
        "python": sys.executable,
        "toplevel": toplevel,
        # Content, not path: regenerated Verilog in a fresh temporary directory reuses the build.
        "sources": [[p.name, _sha256_file(p)] for p in sources],
        "includes": _include_digest(includes),
        "parameters": {k: str(v) for k, v in sorted(parameters.items())},
        "defines": {k: str(v) for k, v in sorted(defines.items())},
        "build_args": list(build_args),
        "timescale": list(timescale),
        # Icarus writes either format from one build (vvp picks it at run time).
        "waves": ("any" if waves else None) if simulator == "icarus" else waves,
    }
    blob = json.dumps(spec, sort_keys=True).encode()
    return hashlib.sha256(blob).hexdigest(), spec


class _Deadline:
    def __init__(self, timeout_s: float) -> None:
        if not timeout_s > 0:
            raise ValueError(f"timeout_s must be positive, got {timeout_s!r}")
        self.timeout_s = float(timeout_s)
        self.end = time.monotonic() + self.timeout_s

    def left(self) -> float:
        return self.end - time.monotonic()


# Set by run() so that build() and simulate() share its one deadline, and their timeout
# messages name the caller's timeout rather than what was left of it.
_RUN_DEADLINE: contextvars.ContextVar[_Deadline | None] = contextvars.ContextVar(
    "_RUN_DEADLINE", default=None)


@contextlib.contextmanager
def _locked(lock_path: Path, deadline: _Deadline, what: str) -> Iterator[None]:
    lock_path.parent.mkdir(parents=True, exist_ok=True)
    with open(lock_path, "a+") as fh:
        # Polling, not a blocking flock, so that waiting for another process's build still
        # honours our own deadline.
        while True:
            try:
                fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except OSError as exc:
                if exc.errno not in (errno.EAGAIN, errno.EACCES):
                    raise
                if deadline.left() <= 0:
                    raise SimulatorError(
                        f"{what}: waited past the {deadline.timeout_s:g} s wall-clock timeout "
                        f"for another process holding {lock_path}") from None
                time.sleep(0.05)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def _child_env(simulator: str, python_path: Sequence[PathLike]) -> dict[str, str]:
    env = tools.simulator_env(simulator)
    # Without this variable cocotb's Runner.test neither checks results nor sys.exit()s
    # mid-way, so the child behaves the same under pytest and plain Python.
    env.pop("PYTEST_CURRENT_TEST", None)
    # The child (and through it the simulator's embedded Python) must import what this
    # process imports: the test module, sim.runner, the project's packages.
    entries = [str(Path(p).resolve()) for p in python_path]
    entries += [p for p in sys.path if p and Path(p).exists()]
    env["PYTHONPATH"] = os.pathsep.join(dict.fromkeys(entries))
    return env


def _start_child(phase: str, spec: dict, spec_path: Path, log_path: Path,
                 env: dict[str, str]) -> subprocess.Popen:
    """Start this module's ``_child_main`` on ``spec`` in its own process group."""
    spec_path.write_text(json.dumps(spec, indent=1))
    with open(log_path, "w") as log:
        return subprocess.Popen([sys.executable, "-m", "sim.runner", phase, str(spec_path)],
                                stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                env=env, cwd=spec_path.parent, start_new_session=True)


def _run_child(phase: str, spec: dict, spec_path: Path, log_path: Path, env: dict[str, str],
               deadline: _Deadline, what: str) -> int:
    """Run this module's ``_child_main`` on ``spec``; kill its process group past the deadline."""
    left = deadline.left()
    if left <= 0:
        raise SimulatorError(f"{what}: no time left of the {deadline.timeout_s:g} s wall-clock "
                             f"timeout before the {phase} started")
    proc = _start_child(phase, spec, spec_path, log_path, env)
    try:
        return proc.wait(timeout=left)
    except subprocess.TimeoutExpired:
        _kill_group(proc)
        raise SimulatorError(
            f"{what}: {phase} ran past the {deadline.timeout_s:g} s wall-clock timeout "
            f"and was killed (log: {log_path})") from None
    except BaseException:
        # Ctrl-C or a pytest timeout in the parent must not leave a simulator running.
        _kill_group(proc)
        raise


def _group_alive(pgid: int) -> bool:
    """Whether a process of group ``pgid`` still runs (zombies do not count)."""
    proc_dir = Path("/proc")
    if not proc_dir.is_dir():
        try:
            os.killpg(pgid, 0)
        except ProcessLookupError:
            return False
        return True
    for entry in proc_dir.iterdir():
        if not entry.name.isdigit():
            continue
        try:
            # Fields after the parenthesised command: state, ppid, pgrp, ...
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
        except (OSError, IndexError):
            continue
        if int(fields[2]) == pgid and fields[0] not in ("Z", "X"):
            return True
    return False


def _kill_group(proc: subprocess.Popen) -> None:
    """End the child's whole process group: the child, the simulator and anything it started."""
    # SIGTERM first so that a simulator can close its waveform file (useful to debug a hang),
    # then SIGKILL whatever is left. The simulator is the child's child, so the child's exit
    # does not say it is gone; and once orphaned its zombie may never be reaped (a container
    # init that does not wait), so liveness is read from /proc, not from kill(pgid, 0).
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, signal.SIGTERM)
    end = time.monotonic() + _KILL_GRACE_S
    while time.monotonic() < end:
        proc.poll()
        if proc.returncode is not None and not _group_alive(proc.pid):
            break
        time.sleep(0.02)
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()


#: What marks an error in a simulator or cocotb log: Verilator's ``%Error``, a compiler's
#: ``error:``, cocotb's ``ERROR`` level, a Python exception's last line.
_ERROR_LINE = re.compile(r"%Error|\berror:|\bERROR\b|^\w*(Error|Exception): ", re.IGNORECASE)


def _last_error_line(log_path: Path) -> str:
    """The first line of ``log_path`` that reports an error, or ``""``.

    Never a warning, an info line or the last line whatever it holds: a simulator that was
    killed leaves cocotb's banner or a test's docstring last, which explains nothing.
    """
    try:
        lines = log_path.read_text(errors="replace").splitlines()
    except OSError:
        return ""
    for line in lines:
        text = line.strip()
        if _ERROR_LINE.search(text) and not re.search(r"\b(WARNING|INFO)\b", text):
            return " ".join(text.split())[:200]
    return ""


def build(sources: Sequence[PathLike], toplevel: str, *, simulator: tools.Simulator = "icarus",
          parameters: Mapping[str, object] | None = None,
          defines: Mapping[str, object] | None = None, includes: Sequence[PathLike] = (),
          build_args: Sequence[str] = (), waves: WaveFormat | None = None,
          timescale: tuple[str, str] = DEFAULT_TIMESCALE, cache_dir: PathLike | None = None,
          timeout_s: float = DEFAULT_TIMEOUT_S) -> Build:
    """Compile Verilog ``sources`` for ``simulator``, or reuse the cached build.

    Parameters
    ----------
    sources : sequence of path
        Verilog / SystemVerilog files (``.v``, ``.sv``), in compile order.
    toplevel : str
        The HDL toplevel module.
    simulator : {"icarus", "verilator"}
    parameters : mapping, optional
        Verilog parameters of the toplevel (``-P`` / ``-G``), fixed at build time.
    defines : mapping, optional
        Preprocessor defines.
    includes : sequence of path
        Include directories; the HDL files in them are part of the cache key.
    build_args : sequence of str
        Extra compiler arguments (Verilator also always gets ``-Wno-fatal``).
    waves : {"vcd", "fst"}, optional
        Compile in waveform support. Verilator needs the format fixed here; Icarus dumps
        either from one build.
    timescale : tuple of str
        ``(unit, precision)`` for modules without a ``timescale`` directive (Amaranth emits
        none); the default ``("1ns", "1ps")`` lets a cocotb ``Clock`` use ``unit="ns"``.
    cache_dir : path, optional
        Root of the build cache (default :func:`default_cache_dir`).
    timeout_s : float
        Wall-clock limit for waiting on the cache lock and compiling.

    Returns
    -------
    Build

    Raises
    ------
    SimulatorError
        When the simulator is missing or broken, the compile fails (the message names the
        first error and the log) or it runs past ``timeout_s``.
    FileNotFoundError
        When a source file does not exist.
    """
    deadline = _RUN_DEADLINE.get() or _Deadline(timeout_s)
    if simulator not in tools.SIMULATORS:
        raise SimulatorError(f"unknown simulator {simulator!r}: expected one of "
                             f"{', '.join(tools.SIMULATORS)}")
    if waves not in (None, "vcd", "fst"):
        raise ValueError(f"waves must be 'vcd', 'fst' or None, got {waves!r}")
    info = tools.find_cached(simulator)
    srcs = [Path(s).resolve(strict=True) for s in sources]
    if not srcs:
        raise ValueError("build() needs at least one source file")
    incs = [Path(i).resolve(strict=True) for i in includes]
    params, defs = dict(parameters or {}), dict(defines or {})
    args = list(build_args)
    if simulator == "verilator":
        args = [*_VERILATOR_ARGS, *args]
        if waves == "fst":
            args.append("--trace-fst")
    key, key_spec = _build_key(simulator, info.version, toplevel, srcs, incs, params, defs,
                               args, timescale, waves)
    cache = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    build_dir = (cache / f"{simulator}-{toplevel}-{key[:16]}").resolve()
    result = Build(simulator, toplevel, build_dir, key, waves, False, tuple(timescale))
    what = f"{simulator} build of {toplevel}"
    stamp = build_dir / STAMP
    with _locked(cache / f".{build_dir.name}.lock", deadline, what):
        if _stamp_matches(stamp, key):
            if simulator == "verilator":
                # A build stamped before its leftovers were removed loses them now.
                keep_only(build_dir, _verilator_keeps(toplevel))
            touch(build_dir)
            return result
        if simulator == "verilator" and waves == "fst":
            tools.check_verilator_fst()
        # An unstamped directory is a build that failed or was killed: start it afresh.
        shutil.rmtree(build_dir, ignore_errors=True)
        build_dir.mkdir(parents=True)
        spec = {"simulator": simulator, "toplevel": toplevel,
                "sources": [str(s) for s in srcs], "includes": [str(i) for i in incs],
                "parameters": params, "defines": {k: str(v) for k, v in defs.items()},
                "build_args": args, "waves": waves is not None, "timescale": list(timescale),
                "build_dir": str(build_dir)}
        log = build_dir / "build.log"
        rc = _run_child("build", spec, build_dir / "build_spec.json", log,
                        _child_env(simulator, ()), deadline, what)
        if rc != 0:
            raise build_failed(what, rc, log, build_dir)
        if simulator == "verilator":
            keep_only(build_dir, _verilator_keeps(toplevel))
        tmp = stamp.with_suffix(".tmp")
        tmp.write_text(json.dumps({"key": key, "spec": key_spec,
                                   "built_at": time.time()}, indent=1))
        tmp.replace(stamp)
    return Build(simulator, toplevel, build_dir, key, waves, True, tuple(timescale))


def build_failed(what: str, rc: int, log: Path, build_dir: Path) -> Exception:
    """The error of a build in ``build_dir`` that ended with exit status ``rc``.

    A build that ran out of room (a full cache file system, ``ulimit -f``) is a
    :class:`~spinal_hw.fsutil.NoRoomError` naming the cache entry: the compiler's last
    line rarely says so, and its log may not have fitted either. The unfinished build is
    removed then, since it only holds the space the next try needs. Any other failure is
    a :class:`SimulatorError` with the log's last error line.
    """
    code = no_room_at(build_dir)
    if code is not None:
        shutil.rmtree(build_dir, ignore_errors=True)
        return NoRoomError(build_dir, code, f"{what}: {build_dir}", cache=_MOVE_CACHE)
    detail = _last_error_line(log)
    return SimulatorError(f"{what} failed (exit {rc}): {detail or 'no output'} (log: {log})")


def keep_only(build_dir: Path, names: Sequence[str]) -> None:
    """Remove everything in ``build_dir`` but the files ``names`` and the stamp: a Verilator
    build's generated C++, objects and precompiled headers (147 MB for the compact design,
    nearly all of it headers) serve no run of its executable."""
    keep = {*names, STAMP}
    for path in build_dir.iterdir():
        if path.name in keep:
            continue
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
        else:
            path.unlink()


def _verilator_keeps(toplevel: str) -> tuple[str, ...]:
    # cocotb runs the executable named after the toplevel, and nothing else of the build.
    return (toplevel, "build.log", "build_spec.json")


def _stamp_matches(stamp: Path, key: str) -> bool:
    try:
        return json.loads(stamp.read_text()).get("key") == key
    except (OSError, ValueError):
        return False


def _wave_format(waves: Path) -> WaveFormat:
    suffix = waves.suffix.lower().lstrip(".")
    if suffix not in ("vcd", "fst"):
        raise ValueError(f"waveform path must end in .vcd or .fst, got {waves}")
    return suffix  # type: ignore[return-value]


def simulate(built: Build, test_module: str, *, test_params: Mapping[str, Any] | None = None,
         testcase: str | Sequence[str] | None = None, waves: PathLike | None = None,
         test_dir: PathLike | None = None, extra_env: Mapping[str, str] | None = None,
         python_path: Sequence[PathLike] = (), seed: int | None = None,
         timeout_s: float = DEFAULT_TIMEOUT_S) -> SimResult:
    """Run the cocotb ``test_module`` on a build and parse its results.

    Parameters
    ----------
    built : Build
        From :func:`build`.
    test_module : str
        Dotted name of the cocotb test module, importable from this process's ``sys.path``
        (plus ``python_path``), e.g. ``"sim.tests_cocotb.proof_accumulator"``.
    test_params : mapping, optional
        JSON-serialisable parameters, read in the module with :func:`load_params`.
    testcase : str or sequence of str, optional
        Run only these tests of the module.
    waves : path, optional
        Write a waveform here; ``.vcd`` or ``.fst``. On Verilator the build must have been
        made with the same ``waves`` format.
    test_dir : path, optional
        Where to run (default: a fresh directory under ``<cache>/runs``).
    extra_env : mapping, optional
        Extra environment variables for the simulation.
    python_path : sequence of path
        Extra directories to import ``test_module`` from.
    seed : int, optional
        cocotb's random seed (``COCOTB_RANDOM_SEED``).
    timeout_s : float
        Wall-clock limit for the whole simulation.

    Returns
    -------
    SimResult
        Per-test outcomes; it does not raise for failed tests (call :meth:`SimResult.check`).

    Raises
    ------
    SimulatorError
        When the simulation runs past ``timeout_s`` or ends without a results file (a crash).
    ValueError
        For a waveform path of another format, or one the build cannot write.
    """
    deadline = _RUN_DEADLINE.get() or _Deadline(timeout_s)
    job = _SimJob.create(built, test_module, test_params, testcase, waves, test_dir,
                         extra_env, seed)
    rc = _run_child("simulation", job.spec, job.run_dir / "test_spec.json", job.log,
                    _child_env(built.simulator, python_path), deadline, job.what)
    return job.result(rc)


@dataclass(frozen=True)
class _SimJob:
    """One simulation's files and child spec, shared by :func:`simulate` and :func:`launch`."""

    built: Build
    test_module: str
    spec: dict
    run_dir: Path
    results_xml: Path
    log: Path
    wave_path: Path | None
    what: str

    @classmethod
    def create(cls, built: Build, test_module: str, test_params: Mapping[str, Any] | None,
               testcase: str | Sequence[str] | None, waves: PathLike | None,
               test_dir: PathLike | None, extra_env: Mapping[str, str] | None,
               seed: int | None) -> _SimJob:
        wave_path = Path(waves).resolve() if waves is not None else None
        if wave_path is not None:
            fmt = _wave_format(wave_path)
            if built.waves is None or (built.simulator == "verilator" and built.waves != fmt):
                raise ValueError(f"build {built.build_dir.name} cannot write {fmt} waveforms: "
                                 f"build it with waves={fmt!r}")
            wave_path.parent.mkdir(parents=True, exist_ok=True)
            with contextlib.suppress(FileNotFoundError):
                wave_path.unlink()
        if test_dir is None:
            runs = built.build_dir.parent / "runs"
            runs.mkdir(parents=True, exist_ok=True)
            run_dir = Path(tempfile.mkdtemp(prefix=f"{built.toplevel}-", dir=runs))
        else:
            run_dir = Path(test_dir).resolve()
            run_dir.mkdir(parents=True, exist_ok=True)
        params_path = run_dir / "params.json"
        params_path.write_text(json.dumps(dict(test_params or {})))
        results_xml = run_dir / "results.xml"
        with contextlib.suppress(FileNotFoundError):
            results_xml.unlink()
        env_extra = dict(extra_env or {})
        env_extra[PARAMS_ENV] = str(params_path)
        spec = {"simulator": built.simulator, "toplevel": built.toplevel,
                "build_dir": str(built.build_dir), "test_dir": str(run_dir),
                "test_module": test_module, "results_xml": str(results_xml),
                "testcase": [testcase] if isinstance(testcase, str) else
                (list(testcase) if testcase is not None else None),
                "extra_env": env_extra, "seed": seed, "timescale": list(built.timescale),
                "waves": str(wave_path) if wave_path else None,
                "wave_format": _wave_format(wave_path) if wave_path else None}
        what = f"{built.simulator} simulation of {test_module} on {built.toplevel}"
        return cls(built, test_module, spec, run_dir, results_xml, run_dir / "sim.log",
                   wave_path, what)

    def result(self, rc: int) -> SimResult:
        if not self.results_xml.is_file():
            detail = _last_error_line(self.log)
            raise SimulatorError(f"{self.what} ended without results (exit {rc}): "
                                 f"{detail or 'no output'} (log: {self.log})")
        tests = parse_results(self.results_xml)
        wave = self.wave_path if self.wave_path and self.wave_path.is_file() else None
        return SimResult(self.built, self.test_module, tests, self.results_xml, self.log,
                         self.run_dir, wave, rc)


def _signal_name(number: int) -> str:
    try:
        return signal.Signals(number).name
    except ValueError:
        return f"signal {number}"


class Running:
    """A simulation started by :func:`launch` that runs until its cocotb test returns.

    The caller talks to the test (a socket, files in ``run_dir``) while it runs, then calls
    :meth:`wait`; :meth:`kill` ends the whole process group (simulator included).
    """

    def __init__(self, job: _SimJob, proc: subprocess.Popen):
        self._job, self._proc = job, proc

    @property
    def run_dir(self) -> Path:
        """Where the simulation runs."""
        return self._job.run_dir

    @property
    def log(self) -> Path:
        """Everything the simulator and cocotb printed so far."""
        return self._job.log

    def alive(self) -> bool:
        """Whether the child (and with it the simulator) still runs."""
        return self._proc.poll() is None

    def last_error(self) -> str:
        """How the simulation ended, so far as known: its exit status or the signal that
        killed it, and the first error line of its log (``""`` while it runs and logs no
        error)."""
        parts = []
        rc = self._proc.poll()
        if rc is not None:
            parts.append(f"killed by {_signal_name(-rc)}" if rc < 0 else f"exit {rc}")
        detail = _last_error_line(self._job.log)
        if detail:
            parts.append(detail)
        return ": ".join(parts)

    def wait(self, timeout_s: float) -> SimResult:
        """Wait for the simulation to end (killing it past ``timeout_s``) and parse results."""
        try:
            rc = self._proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.kill()
            raise SimulatorError(f"{self._job.what} did not end within {timeout_s:g} s and "
                                 f"was killed (log: {self._job.log})") from None
        return self._job.result(rc)

    def kill(self) -> None:
        """End the simulation's process group now."""
        _kill_group(self._proc)


def launch(built: Build, test_module: str, *, test_params: Mapping[str, Any] | None = None,
           test_dir: PathLike | None = None, extra_env: Mapping[str, str] | None = None,
           python_path: Sequence[PathLike] = (), seed: int | None = None,
           waves: PathLike | None = None) -> Running:
    """Start the cocotb ``test_module`` on a build without waiting for it.

    For long-lived benches that serve requests (:class:`sim.session.RTLSession`); the
    parameters are those of :func:`simulate`.
    """
    job = _SimJob.create(built, test_module, test_params, None, waves, test_dir, extra_env,
                         seed)
    proc = _start_child("simulation", job.spec, job.run_dir / "test_spec.json", job.log,
                        _child_env(built.simulator, python_path))
    return Running(job, proc)


def run(sources: Sequence[PathLike], toplevel: str, test_module: str, *,
        simulator: tools.Simulator = "icarus", parameters: Mapping[str, object] | None = None,
        defines: Mapping[str, object] | None = None, includes: Sequence[PathLike] = (),
        build_args: Sequence[str] = (), test_params: Mapping[str, Any] | None = None,
        testcase: str | Sequence[str] | None = None, waves: PathLike | None = None,
        timescale: tuple[str, str] = DEFAULT_TIMESCALE, cache_dir: PathLike | None = None,
        test_dir: PathLike | None = None, extra_env: Mapping[str, str] | None = None,
        python_path: Sequence[PathLike] = (), seed: int | None = None,
        timeout_s: float = DEFAULT_TIMEOUT_S) -> SimResult:
    """:func:`build` (or reuse) then :func:`simulate`, within one wall-clock ``timeout_s``.

    The waveform format for the build follows the suffix of ``waves``. The other parameters
    are those of :func:`build` and :func:`simulate`.

    Returns
    -------
    SimResult

    Raises
    ------
    SimulatorError
        See :func:`build` and :func:`simulate`; ``timeout_s`` bounds both phases together.
    """
    fmt = _wave_format(Path(waves)) if waves is not None else None
    token = _RUN_DEADLINE.set(_Deadline(timeout_s))
    try:
        built = build(sources, toplevel, simulator=simulator, parameters=parameters,
                      defines=defines, includes=includes, build_args=build_args, waves=fmt,
                      timescale=timescale, cache_dir=cache_dir, timeout_s=timeout_s)
        return simulate(built, test_module, test_params=test_params, testcase=testcase,
                        waves=waves, test_dir=test_dir, extra_env=extra_env,
                        python_path=python_path, seed=seed, timeout_s=timeout_s)
    finally:
        _RUN_DEADLINE.reset(token)


def parse_results(results_xml: PathLike) -> tuple[TestResult, ...]:
    """Read cocotb's xUnit results file.

    Parameters
    ----------
    results_xml : path

    Returns
    -------
    tuple of TestResult
        One per ``<testcase>``, in file order.
    """
    root = ElementTree.parse(results_xml).getroot()
    out: list[TestResult] = []
    for case in root.iter("testcase"):
        outcome, message, trace = "passed", None, None
        for tag in ("failure", "error", "skipped"):
            el = case.find(tag)
            if el is not None:
                outcome = {"failure": "failed"}.get(tag, tag)
                message = el.get("message")
                trace = el.text
                break
        props = {p.get("name"): p.get("value") for p in case.iter("property")}
        duration = props.get("sim_time_duration")
        out.append(TestResult(
            name=case.get("name", ""), module=case.get("classname", ""), outcome=outcome,
            message=message, traceback=trace, wall_time_s=float(case.get("time", 0.0)),
            sim_time_ns=float(duration) if duration is not None else None))
    return tuple(out)


# --- child process ---------------------------------------------------------------------------
# Everything below runs in the child that `_run_child` starts (`python -m sim.runner PHASE
# SPEC`), so that cocotb's runner, its sys.exit() calls and any hung simulator stay out of
# the caller's process.


def _child_build(spec: dict) -> int:
    from cocotb_tools.runner import get_runner

    runner = get_runner(spec["simulator"])
    runner.build(sources=spec["sources"], includes=spec["includes"],
                 defines=spec["defines"], parameters=spec["parameters"],
                 build_args=spec["build_args"], hdl_toplevel=spec["toplevel"],
                 build_dir=spec["build_dir"], waves=spec["waves"],
                 timescale=tuple(spec["timescale"]), always=True)
    return 0


def _child_test(spec: dict) -> int:
    from cocotb_tools.runner import get_runner

    test_args: list[str] = []
    plusargs: list[str] = []
    if spec["waves"]:
        if spec["simulator"] == "icarus":
            plusargs.append(f"+dumpfile_path={spec['waves']}")
            # cocotb appends vvp's `-fst` after the plusargs and the last format flag wins;
            # SIM_CMD_SUFFIX is the one slot after it.
            suffix = os.environ.get("SIM_CMD_SUFFIX", "")
            os.environ["SIM_CMD_SUFFIX"] = f"{suffix} -{spec['wave_format']}".strip()
        else:
            test_args += ["--trace-file", spec["waves"]]
    runner = get_runner(spec["simulator"])
    try:
        runner.test(test_module=spec["test_module"], hdl_toplevel=spec["toplevel"],
                    hdl_toplevel_lang="verilog",
                    build_dir=spec["build_dir"], test_dir=spec["test_dir"],
                    results_xml=spec["results_xml"], testcase=spec["testcase"],
                    extra_env=spec["extra_env"], seed=spec["seed"],
                    waves=spec["waves"] is not None, test_args=test_args, plusargs=plusargs,
                    timescale=tuple(spec["timescale"]))
    except SystemExit as exc:
        # Runner.test exits with the simulator's status; the results file says the rest.
        return exc.code if isinstance(exc.code, int) else 1
    return 0


def _child_main(argv: Sequence[str]) -> int:
    phase, spec_path = argv
    spec = json.loads(Path(spec_path).read_text())
    if phase == "build":
        return _child_build(spec)
    if phase == "simulation":
        return _child_test(spec)
    raise SystemExit(f"unknown phase {phase!r}")


if __name__ == "__main__":
    sys.exit(_child_main(sys.argv[1:]))
