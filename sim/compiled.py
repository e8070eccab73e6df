"""The compiled Verilator harness: ``spinal_tb`` with a small C++ main, no cocotb, no VPI.

cocotb's Verilator build adds ``--public-flat-rw`` (every internal signal a writable variable,
716 -> 4,057 in the compact design's model) and the self-clocking harness needs ``--timing``;
together with cocotb's loop they made the simulator ten times slower than a plain C++
testbench (issue 16). :func:`build` instead compiles the harness (rendered with
``self_clocked=False``) and :file:`sim/verilator_main.cpp` with::

    verilator --cc --exe --build -O3 --x-assign fast --x-initial fast --top-module spinal_tb

The C++ main touches only ``spinal_tb``'s ports (``clk``, ``rst``, ``reload``,
``finished``), so no signal is public and the optimiser is free. It speaks the request
protocol of :mod:`sim.session` over the same Unix socket as :mod:`sim.cocotb_session`, so the
host side has one implementation of it. A waveform run is its own build (``--trace`` or
``--trace-fst`` in the cache key): ordinary runs pay nothing for tracing.

Builds are cached by content like :func:`sim.runner.build` (same key schema, lock and stamp),
with the C++ main, the headers beside it (:file:`sim/socket_loop.h`) and the flags in the key.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import time
from collections.abc import Sequence
from pathlib import Path

from sim import runner, tools
from spinal_hw.cache import touch
from spinal_hw.errors import SimulatorError

__all__ = ["EXE", "MAIN", "OPT_ARGS", "Process", "build", "build_executable", "launch"]

#: The C++ main compiled with every harness build.
MAIN = Path(__file__).with_name("verilator_main.cpp")
#: The executable's name in the build directory.
EXE = "spinal_tb_exe"
#: Optimisation flags of every build (the plain C++ limit of bench/ uses the same): Verilator's
#: own, and the C++ at -O2 rather than verilated.mk's -Os (about 1.3x faster here).
OPT_ARGS = ("-O3", "--x-assign", "fast", "--x-initial", "fast", "-CFLAGS", "-O2")
_TIMESCALE = ("1ns", "1ps")
#: What a build keeps once linked (:func:`sim.runner.keep_only`).
_KEEPS = (EXE, "build.log")


def build(sources: Sequence[runner.PathLike], toplevel: str = "spinal_tb", *,
          waves: runner.WaveFormat | None = None, optimize: bool = True,
          cache_dir: runner.PathLike | None = None,
          timeout_s: float = runner.DEFAULT_TIMEOUT_S) -> runner.Build:
    """Compile the harness ``sources`` with the C++ main, or reuse the cached build.

    Parameters
    ----------
    sources : sequence of path
        The design and the harness rendered with ``self_clocked=False``.
    toplevel : str
        The harness module (the C++ main is written for ``spinal_tb``'s ports).
    waves : {"vcd", "fst"}, optional
        Compile in tracing of that format (a separate build).
    optimize : bool
        ``False`` compiles the C++ at ``-O0``: quicker to build, slower to run, the right
        trade for many small test designs. Verilator's own flags stay :data:`OPT_ARGS`.
    cache_dir : path, optional
        Root of the build cache (default :func:`sim.runner.default_cache_dir`).
    timeout_s : float
        Wall-clock limit for waiting on the cache lock and compiling.

    Returns
    -------
    sim.runner.Build
        ``simulator="verilator"``; the executable is ``build_dir / EXE``.

    Raises
    ------
    SimulatorError
        When Verilator is missing, the compile fails (naming the first error and the log)
        or it runs past ``timeout_s``.
    """
    return build_executable(sources, MAIN, toplevel, kind="verilator-exe",
                            label="compiled harness", waves=waves, optimize=optimize,
                            cache_dir=cache_dir, timeout_s=timeout_s)


def build_executable(sources: Sequence[runner.PathLike], main: Path, toplevel: str, *,
                     kind: str, label: str, args: Sequence[str] = (),
                     defines: dict[str, int] | None = None,
                     waves: runner.WaveFormat | None = None, optimize: bool = True,
                     cache_dir: runner.PathLike | None = None,
                     timeout_s: float = runner.DEFAULT_TIMEOUT_S) -> runner.Build:
    """Compile Verilog ``sources`` and the C++ ``main`` into ``build_dir / EXE`` with
    :data:`OPT_ARGS`, or reuse the cached build (the harness's :func:`build`, the AXI
    bench's :func:`sim.axi_backend.build`).

    ``kind`` names the build in its cache key and folder, ``label`` in messages; ``args``
    are more Verilator flags and ``defines`` the C++ main's ``-D`` macros (both in the key);
    the other parameters are :func:`build`'s. The headers next to ``main`` (every ``*.h`` in
    its folder, such as :file:`sim/socket_loop.h`) are in the key too: the main includes
    them by a quoted ``#include``, which the compiler finds in the main's own folder.
    """
    deadline = runner._Deadline(timeout_s)
    if waves not in (None, "vcd", "fst"):
        raise ValueError(f"waves must be 'vcd', 'fst' or None, got {waves!r}")
    info = tools.find_cached("verilator")
    srcs = [Path(s).resolve(strict=True) for s in sources]
    defines = dict(defines or {})
    flags = ["-Wno-fatal", *OPT_ARGS, *args,
             *(a for k, v in defines.items() for a in ("-CFLAGS", f"-D{k}={v}"))]
    if not optimize:
        # CFLAGS come after OPT_FAST (-Os) on the compile line and this -O0 after OPT_ARGS'
        # -O2: the last -O wins.
        flags += ["-CFLAGS", "-O0"]
    if waves:
        flags.append("--trace-fst" if waves == "fst" else "--trace")
    main = Path(main).resolve(strict=True)
    # Every header there, not only those the main includes today: parsing #include lines
    # would miss a header included by a header, and a stale executable is silent.
    headers = sorted(main.parent.glob("*.h"))
    key, spec = runner._build_key(kind, info.version, toplevel, [*srcs, main, *headers], [],
                                  {}, defines, flags, _TIMESCALE, waves)
    cache = Path(cache_dir) if cache_dir is not None else runner.default_cache_dir()
    build_dir = (cache / f"{kind}-{toplevel}-{key[:16]}").resolve()
    what = f"verilator build of {toplevel} ({label})"
    stamp = build_dir / runner.STAMP
    with runner._locked(cache / f".{build_dir.name}.lock", deadline, what):
        if runner._stamp_matches(stamp, key) and (build_dir / EXE).is_file():
            runner.keep_only(build_dir, _KEEPS)
            touch(build_dir)
            return runner.Build("verilator", toplevel, build_dir, key, waves, False,
                                _TIMESCALE)
        if waves == "fst":
            tools.check_verilator_fst()
        shutil.rmtree(build_dir, ignore_errors=True)
        build_dir.mkdir(parents=True)
        log = build_dir / "build.log"
        # --no-timing: the C++ main drives the clock; the only delays left are Yosys's
        # `initial #1` kicks of its always @* blocks, which then run at time 0.
        command = ["verilator", "--cc", "--exe", "--build", "-j", "2", "-Mdir", str(build_dir),
                   "--top-module", toplevel, "-o", EXE, "--no-timing",
                   "--timescale", "/".join(_TIMESCALE),
                   *flags, str(main), *(str(s) for s in srcs)]
        with open(log, "w") as fh:
            proc = subprocess.Popen(command, stdout=fh, stderr=subprocess.STDOUT,
                                    stdin=subprocess.DEVNULL,
                                    env=tools.simulator_env("verilator"), cwd=build_dir,
                                    start_new_session=True)
        try:
            rc = proc.wait(timeout=max(deadline.left(), 0.001))
        except subprocess.TimeoutExpired:
            runner._kill_group(proc)
            raise SimulatorError(f"{what} ran past the {timeout_s:g} s wall-clock timeout "
                                 f"and was killed (log: {log})") from None
        except BaseException:
            runner._kill_group(proc)
            raise
        if rc != 0 or not (build_dir / EXE).is_file():
            raise runner.build_failed(what, rc, log, build_dir)
        runner.keep_only(build_dir, _KEEPS)
        tmp = stamp.with_suffix(".tmp")
        tmp.write_text(json.dumps({"key": key, "spec": spec, "built_at": time.time()}, indent=1))
        tmp.replace(stamp)
    return runner.Build("verilator", toplevel, build_dir, key, waves, True, _TIMESCALE)


class Process:
    """The compiled harness running in ``run_dir``, serving requests on a socket.

    The same surface as :class:`sim.runner.Running` (``alive``, ``last_error``, ``log``,
    ``wait``, ``kill``), so that :class:`sim.session.RTLSession` drives either.
    """

    def __init__(self, proc: subprocess.Popen, run_dir: Path, log: Path):
        self._proc, self.run_dir, self.log = proc, run_dir, log

    def alive(self) -> bool:
        """Whether the simulator still runs."""
        return self._proc.poll() is None

    def last_error(self) -> str:
        """Its exit status or the signal that killed it, and the first error line of its log
        (``""`` while it runs and logs no error)."""
        parts = []
        rc = self._proc.poll()
        if rc is not None:
            parts.append(f"killed by {runner._signal_name(-rc)}" if rc < 0 else f"exit {rc}")
        detail = runner._last_error_line(self.log)
        if detail:
            parts.append(detail)
        return ": ".join(parts)

    def wait(self, timeout_s: float) -> int:
        """Wait for the process to end (killing it past ``timeout_s``); its exit status."""
        try:
            return self._proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.kill()
            raise SimulatorError(f"the compiled harness did not end within {timeout_s:g} s "
                                 f"and was killed (log: {self.log})") from None

    def kill(self) -> None:
        """End the simulator now."""
        runner._kill_group(self._proc)


def launch(built: runner.Build, run_dir: Path, socket_path: str,
           waves: runner.PathLike | None = None) -> Process:
    """Start the compiled harness of ``built`` in ``run_dir``, connecting to ``socket_path``;
    ``waves`` (a build with tracing of its format) is the waveform file to write."""
    argv = [str(built.build_dir / EXE), socket_path]
    if waves is not None:
        wave_path = Path(waves).resolve()
        fmt = wave_path.suffix.lower().lstrip(".")
        if built.waves != fmt:
            raise ValueError(f"build {built.build_dir.name} cannot write {fmt} waveforms: "
                             f"build it with waves={fmt!r}")
        wave_path.parent.mkdir(parents=True, exist_ok=True)
        wave_path.unlink(missing_ok=True)
        argv.append(str(wave_path))
    log = run_dir / "sim.log"
    with open(log, "w") as fh:
        proc = subprocess.Popen(argv, stdout=fh, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL, cwd=run_dir, start_new_session=True)
    return Process(proc, run_dir, log)
