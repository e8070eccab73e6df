"""One RTL simulator process kept alive across many inference requests.

The co-simulation streams one control step after another to the accelerator; building or
even restarting the simulator per step would cost seconds each. :class:`RTLSession`
generates and builds the design once (cached by content, :mod:`sim.runner`), starts the
simulator with :mod:`sim.cocotb_session` and then, per :meth:`RTLSession.run`, writes the
batch's input files, sends one request line over a Unix socket and reads the harness's
result files back. On Verilator the simulator is the compiled harness
(:mod:`sim.compiled`, a C++ main, no cocotb), on Icarus the cocotb module; both answer the
same request lines, so this class is the one host side of the protocol. The simulated design is
reset between batches (the accelerator keeps no
state across inferences, :class:`~spinal_hw.params.HardwareParams` refuses
``persistent_state``), so a batch's results do not depend on the batches before it.

::

    with RTLSession(artifact, "verilator") as rtl:
        for xq in batches:               # [n <= capacity, T, d_in] input words
            run = rtl.run(xq)            # RTLRun: actions_int, counters (cycles, ...)
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from quantize.artifact import Artifact
from spinal_hw.config import ArrayConfig
from spinal_hw.errors import SimulatorError

from . import compiled, runner
from .link import SimulatorLink
from .results import RTLRun
from .verilog_backend import (
    SIMULATORS,
    keep_note,
    prepare,
    read_outputs,
    release,
    timeout_cycles,
    write_inputs,
)

__all__ = ["RTLSession"]


class RTLSession:
    """A running simulator serving batches of input words; see the module docstring.

    Parameters
    ----------
    artifact : Artifact
    simulator : {"icarus", "verilator"}
    capacity : int
        Most vectors per :meth:`run` (the harness's memory depth).
    array : ArrayConfig, optional
        Overrides the artifact's array parameters.
    timeout_s : float
        Wall-clock limit for the build and start, and for each request.
    work_dir : path, optional
        Where the harness and the run files go (default: a scratch directory, removed by
        :meth:`close`).
    optimize : bool
        Verilator only: ``False`` compiles the model's C++ at ``-O0``.
    keep_build : bool
        Keep the scratch directory after :meth:`close`. It is kept anyway once the start or
        a request failed, and that error names it.
    waves : path, optional
        Write a waveform of the whole session here (``.vcd`` or ``.fst``; a build of its own).

    Raises
    ------
    SimulatorError
        When the build fails, the simulator does not connect within ``timeout_s``, or it
        dies or stops answering during a request (the message names the request).
    """

    def __init__(self, artifact: Artifact, simulator: str, *, capacity: int = 16,
                 array: ArrayConfig | None = None, timeout_s: float = 600.0,
                 work_dir: str | Path | None = None, optimize: bool = True,
                 keep_build: bool = False, waves: str | Path | None = None):
        if simulator not in SIMULATORS:
            raise SimulatorError(f"unknown simulator {simulator!r} (expected one of "
                                 f"{SIMULATORS})")
        self.simulator, self.timeout_s = simulator, float(timeout_s)
        self.requests = 0
        #: Clock cycles simulated and the simulator's wall-clock seconds for them, summed over
        #: requests (the compiled Verilator harness reports them; they stay 0 on Icarus).
        self.sim_cycles, self.sim_seconds = 0, 0.0
        #: The socket the simulator connects to and the request lines over it.
        self.link: SimulatorLink | None = None
        self._keep_build, self._failed = keep_build, False
        fmt = Path(waves).suffix.lstrip(".").lower() if waves else None
        self._prep = prepare(artifact, simulator, capacity, array=array, timeout_s=timeout_s,
                             work_dir=work_dir, optimize=optimize, waves=fmt)
        self.info = self._prep.info
        self.run_dir = self._prep.work / f"session-{simulator}"
        try:
            # Placeholder inputs so that the harness's time-0 $readmemh finds its files.
            write_inputs(self.run_dir, self.info, np.zeros((0, 1, 1), dtype=np.int64))
            self.link = SimulatorLink(simulator, self.timeout_s)
            if simulator == "verilator":
                process = compiled.launch(self._prep.built, self.run_dir, self.link.path,
                                          waves)
            else:
                process = runner.launch(self._prep.built, "sim.cocotb_session",
                                        test_dir=self.run_dir, waves=waves,
                                        test_params={"socket": self.link.path})
            self.link.connect(process)
        except BaseException as err:
            self._failure(err)
            self.close()
            raise

    def _failure(self, err: BaseException) -> None:
        """Keep the scratch directory for a failure (not an interrupt) and name it."""
        if isinstance(err, Exception):
            self._failed = True
            if self._prep.scratch:
                keep_note(err, self._prep.work)

    @property
    def capacity(self) -> int:
        """Most vectors one :meth:`run` takes."""
        return self._prep.capacity

    def run(self, xq: np.ndarray, *, idle: float = 0.0, backpressure: float = 0.0,
            seed: int = 1, reset_at: int | None = None) -> RTLRun:
        """Run input words ``xq [n, T, d_in]`` (``n <= capacity``); one request.

        ``idle`` and ``backpressure`` are the harness's stall probabilities (LFSR ``seed``);
        ``reset_at`` resets the design again that many cycles into the batch (the harness
        restarts every vector), to prove a reset in the middle of an inference.
        """
        if self.link is None or not self.link.connected:
            raise SimulatorError(f"{self.simulator} session is closed")
        n, steps, _ = xq.shape
        if not 1 <= n <= self.capacity:
            raise SimulatorError(f"a session request takes 1 to {self.capacity} vectors, "
                                 f"not {n}")
        self.requests += 1
        try:
            return self._request(xq, n, steps, idle, backpressure, seed, reset_at)
        except BaseException as err:
            self._failure(err)
            raise

    def _request(self, xq: np.ndarray, n: int, steps: int, idle: float, backpressure: float,
                 seed: int, reset_at: int | None) -> RTLRun:
        for name in ("results.hex", "counters.hex"):
            (self.run_dir / name).unlink(missing_ok=True)
        write_inputs(self.run_dir, self.info, xq, idle=idle, backpressure=backpressure,
                     seed=seed)
        timeout = int(timeout_cycles(self.info, steps, n, max(idle, backpressure)))
        request = f"run {n} {timeout}" + (f" {int(reset_at)}" if reset_at else "")
        answer, = self.link.exchange([request], self.requests)
        words = answer.split()
        if words[:1] == ["done"] and len(words) == 3:
            # The compiled harness says what it simulated and how long that took.
            self.sim_cycles += int(words[1])
            self.sim_seconds += float(words[2])
        elif answer != "done":
            raise SimulatorError(f"{self.simulator} session, request {self.requests}: "
                                 f"{answer.removeprefix('error ')}")
        return read_outputs(self.run_dir, self.info, n, steps)

    def close(self) -> None:
        """Ask the simulator to finish, wait briefly, and kill it if it does not; remove the
        socket and, unless kept (see the class), the scratch directory."""
        if self.link is not None:
            self.link.close()
        if not self._failed:
            release(self._prep, self._keep_build)

    def __enter__(self) -> RTLSession:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
