"""The ``verilator-axi`` backend: the AXI shell on Verilator, driven by the host driver.

Where ``verilator`` runs the bare core under a Verilog harness, this backend runs the design
a board would hold, ``<prefix>_axi`` (``spinal-hw generate --shell axi``,
:mod:`spinal_hw.shell`), and talks to it only through
:class:`spinal_hw.shell.driver.SpinalDriver`: the driver identifies the design from its
registers, sends each inference's words as one AXI4-Stream packet, takes the action packet
and reads every counter over AXI4-Lite. So the host code that runs in a co-simulation
(``spinal-hw cosim --backend verilator-axi``) is the code that runs beside a board; only the
transport differs (:class:`SocketTransport` here, :class:`~spinal_hw.shell.driver.MmioTransport`
there).

No Python runs per clock cycle. :file:`sim/axi_main.cpp` is a C++ bench compiled with the
shell by Verilator: it owns ``aclk`` and ``aresetn``, an AXI4-Stream source and sink and an
AXI4-Lite master, and answers one line per bus transaction over a Unix socket; an inference
is three request lines in two round trips (the token packet goes with the request for the
action packet; the counters are read in one request). One simulator process serves a
backend until :meth:`AxiVerilatorBackend.close`, like ``verilator``'s
:class:`sim.session.RTLSession`.

Caches, both keyed by content: the generated shell (:func:`shell_design`: the design key
of :func:`spinal_hw.generate.design_key` and the shell's sources, under ``gen-axi`` in the
tool's cache) and the Verilator build (:func:`build`: the Verilog, the C++ bench and the
flags, under :func:`sim.runner.default_cache_dir`, with the runner's lock and stamp). A
second backend of the same design only starts the process.

A design with external weights has the shell's AXI4 read master: the bench then also holds
the memory it reads (``mem/weights_ext.hex`` at :data:`WEIGHT_BASE`, which the driver
writes), with the read latency that gives the bare core's cycles.
"""

from __future__ import annotations

import asyncio
import hashlib
import json
import shutil
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from quantize.artifact import Artifact
from quantize.backends import Backend, Result, register_backend
from spinal_hw.config import ArrayConfig
from spinal_hw.errors import InputError, SimulatorError

from . import compiled, runner
from .backends import _result
from .link import SimulatorLink
from .results import RTLRun
from .verilog_backend import keep_note

__all__ = ["AXI_MAIN", "AxiSession", "AxiVerilatorBackend", "SocketTransport", "build",
           "run_axi", "shell_design"]

#: The C++ bench compiled with every shell build.
AXI_MAIN = Path(__file__).with_name("axi_main.cpp")
#: The name prefix of the generated shell (its top is ``<prefix>_axi``).
PREFIX = "spinal"
#: The bench's C++ class of the top, whatever the module's name (``verilator --prefix``).
_CLASS = "Vshell"
#: Where the bench's AXI4 memory puts the external weights (``WEIGHT_BASE_HI:LO``): above
#: 4 GiB, so both halves of the register are exercised.
WEIGHT_BASE = 0x1_2340_0000


def shell_design(artifact: Artifact, array: ArrayConfig | None = None
                 ) -> tuple[Path, dict[str, Any]]:
    """The AXI shell of ``artifact`` (``generate --shell axi``, prefix :data:`PREFIX`) from
    a content-keyed cache, generated on a miss; ``(directory, its <top>.json)``.

    Raises
    ------
    InputError
        A design the shell refuses (an external bus width its read master cannot take).
    """
    import spinal_hw.shell
    from spinal_hw.fsutil import cached_directory
    from spinal_hw.generate import design_key, generate
    from spinal_hw.paths import cache_dir

    h = hashlib.sha256(design_key(artifact, array).encode())
    # The shell's code is not in the generator's digest (GENERATOR_SOURCES): added here.
    for src in sorted(Path(spinal_hw.shell.__file__).parent.glob("*.py")):
        h.update(src.name.encode() + b"\0" + src.read_bytes())
    out = cached_directory(cache_dir("gen-axi"), h.hexdigest()[:32], f"{PREFIX}_axi.json",
                           lambda d: generate(artifact, d, array, shell="axi", name=PREFIX))
    info_path = out / f"{PREFIX}_axi.json"
    return out, json.loads(info_path.read_text())


def _defines(info: dict[str, Any]) -> dict[str, int]:
    shell = info["shell"]
    for key in ("token_bytes", "action_bytes"):
        if not 1 <= shell[key] <= 8:
            raise InputError(f"verilator-axi: {info['top']}.json shell.{key} is {shell[key]}; "
                             f"the bench drives streams of 1 to 8 bytes")
    defines = {"TOKEN_BYTES": shell["token_bytes"], "ACTION_BYTES": shell["action_bytes"]}
    par = info["parameters"]
    if par["external_weights"]:
        # The bench's AXI4 memory for the shell's read master (RDATA of this width).
        defines["AXI_DATA_BITS"] = par["external_bus_bits"]
    return defines


def build(design: Path, info: dict[str, Any], *, waves: runner.WaveFormat | None = None,
          optimize: bool = True, cache_dir: runner.PathLike | None = None,
          timeout_s: float = runner.DEFAULT_TIMEOUT_S) -> runner.Build:
    """Compile the shell of ``design`` with :data:`AXI_MAIN`, or reuse the cached build.

    The flags are :data:`sim.compiled.OPT_ARGS` (``optimize=False`` adds ``-O0`` for the
    C++), ``--prefix Vshell`` and the streams' bytes as defines; ``waves`` (``"vcd"`` or
    ``"fst"``) compiles in tracing, a build of its own. The executable is
    ``build_dir / sim.compiled.EXE``, so :func:`sim.compiled.launch` starts it.

    Raises
    ------
    SimulatorError
        Verilator missing, the compile failing (its first error and the log named) or
        running past ``timeout_s``.
    """
    top = info["top"]
    return compiled.build_executable([design / f"{top}.v"], AXI_MAIN, top,
                                     kind="verilator-axi-exe", label="AXI bench",
                                     args=("--prefix", _CLASS), defines=_defines(info),
                                     waves=waves, optimize=optimize, cache_dir=cache_dir,
                                     timeout_s=timeout_s)


class AxiSession:
    """The compiled AXI bench of one design, running, and its request line protocol
    (:file:`sim/axi_main.cpp`).

    Parameters
    ----------
    artifact : Artifact
    array : ArrayConfig, optional
        Overrides the artifact's array parameters.
    timeout_s : float
        Wall-clock limit for the build and start, and for each request.
    work_dir : path, optional
        Where the bench runs (its log; default: a scratch directory, removed by
        :meth:`close` unless the start or a request failed, which names it).
    optimize : bool
        ``False`` compiles the C++ at ``-O0``.
    keep_build : bool
        Keep the scratch directory after :meth:`close`.
    waves : path, optional
        Write a waveform of the whole session here (``.vcd`` or ``.fst``) and, when the
        session closes, a GTKWave save file beside it (:func:`sim.gtkw.write_save_file`,
        same name, ``.gtkw``).

    Raises
    ------
    InputError
        A design this bench cannot run (:func:`shell_design`).
    SimulatorError
        The build failing, the bench not connecting within ``timeout_s``, or dying or not
        answering during a request (the message names it).
    """

    def __init__(self, artifact: Artifact, *, array: ArrayConfig | None = None,
                 timeout_s: float = 600.0, work_dir: str | Path | None = None,
                 optimize: bool = True, keep_build: bool = False,
                 waves: str | Path | None = None):
        self.waves = Path(waves) if waves else None
        fmt = self.waves.suffix.lstrip(".").lower() if self.waves else None
        if fmt not in (None, "vcd", "fst"):
            raise InputError(f"--waves: {waves} must end in .vcd or .fst")
        self.timeout_s = float(timeout_s)
        self.artifact, self.array = artifact, array
        self.design, self.info = shell_design(artifact, array)
        self.requests = 0
        self.save_file: Path | None = None
        #: The socket the bench connects to and the request lines over it.
        self.link: SimulatorLink | None = None
        self._keep, self._failed = keep_build, False
        self.built = build(self.design, self.info, waves=fmt, optimize=optimize,
                           timeout_s=timeout_s)
        self._scratch = not work_dir
        self.work = (Path(tempfile.mkdtemp(prefix="spinal-axi-")) if self._scratch
                     else Path(work_dir))
        self.run_dir = self.work / "session-verilator-axi"
        try:
            self.run_dir.mkdir(parents=True, exist_ok=True)
            # The design's memory images where a $readmemh of "mem/..." looks for them.
            mem = self.run_dir / "mem"
            if not mem.exists():
                mem.symlink_to((self.design / "mem").resolve(), target_is_directory=True)
            self.link = SimulatorLink("verilator-axi", self.timeout_s)
            self.link.connect(compiled.launch(self.built, self.run_dir, self.link.path,
                                              self.waves))
        except BaseException as err:
            self._failure(err)
            self.close()
            raise

    def _failure(self, err: BaseException) -> None:
        if isinstance(err, Exception):
            self._failed = True
            if self._scratch:
                keep_note(err, self.work)

    def request(self, line: str) -> str:
        """Send one request line, return the answer (an ``error`` answer raised)."""
        return self.requests_in_order([line])[-1]

    def requests_in_order(self, lines: list[str]) -> list[str]:
        """Send request ``lines`` at once (one write: the bench serves them in order) and
        return their answers; the first ``error`` answer is raised, naming its request."""
        if self.link is None or not self.link.connected:
            raise SimulatorError("verilator-axi session is closed")
        first = self.requests + 1
        self.requests += len(lines)
        try:
            answers = self.link.exchange(lines, self.requests)
        except BaseException as err:
            self._failure(err)
            raise
        for k, (line, answer) in enumerate(zip(lines, answers, strict=True)):
            if answer.startswith("error"):
                err = SimulatorError(f"verilator-axi session, request {first + k} "
                                     f"({line.split(' ', 1)[0]}): "
                                     f"{answer.removeprefix('error ')}")
                self._failure(err)
                raise err
        return answers

    def stats(self) -> tuple[int, float]:
        """Clock cycles simulated since the start and the bench's wall seconds for them."""
        _, cycles, seconds = self.request("stats").split()
        return int(cycles), float(seconds)

    def close(self) -> None:
        """Ask the bench to finish (closing its trace), kill it if it does not; write the
        waveform's GTKWave save file; remove the socket and, unless kept, the scratch
        directory."""
        ran = self.link is not None and self.link.process is not None
        if self.link is not None:
            self.link.close()
            self.link = None
        if ran and self.waves is not None and self.waves.is_file() and not self._failed:
            from spinal_hw.fsutil import sibling_target
            from spinal_hw.params import HardwareParams

            from .gtkw import write_save_file

            # verify hands the bench the waveform's hidden sibling, renamed into place after
            # the run: the save file belongs beside, and names, the waveform's own name.
            final = sibling_target(self.waves.name)
            self.save_file = write_save_file(
                self.waves.with_name(final) if final else self.waves, self.design, self.info,
                hw=HardwareParams.from_artifact(self.artifact, self.array))
        if self._scratch and not self._keep and not self._failed:
            shutil.rmtree(self.work, ignore_errors=True)

    def __enter__(self) -> AxiSession:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class SocketTransport:
    """:class:`spinal_hw.shell.driver.Transport` over an :class:`AxiSession`: each method
    is one request line to the compiled bench (the counters' reads one line for all; a
    token packet travels with the next request).

    Parameters
    ----------
    session : AxiSession
    timeout_cycles : int
        Clock cycles :meth:`recv` and :meth:`wait_irq` run at most.
    """

    def __init__(self, session: AxiSession, timeout_cycles: int):
        self.session, self.timeout_cycles = session, int(timeout_cycles)
        #: Token packets sent but not yet written to the socket: they go out with the next
        #: request, in order (the bench queues them at once, so no cycle is lost), which
        #: saves an inference a round trip.
        self._pending: list[str] = []

    def _ask(self, line: str) -> str:
        lines, self._pending = [*self._pending, line], []
        return self.session.requests_in_order(lines)[-1]

    async def read32(self, offset: int) -> int:
        return (await self.read_many([offset]))[0]

    async def read_many(self, offsets: list[int]) -> list[int]:
        words = self._ask("read " + " ".join(f"{o:x}" for o in offsets)).split()[1:]
        out = []
        for offset, word in zip(offsets, words, strict=True):
            resp, value = (int(x, 16) for x in word.split(":"))
            if resp:
                raise SimulatorError(f"verilator-axi: the read of register 0x{offset:03x} "
                                     f"answered RRESP {resp:02b}")
            out.append(value)
        return out

    async def write32(self, offset: int, value: int) -> None:
        resp = int(self._ask(f"write {offset:x} {value & 0xFFFF_FFFF:x}").split()[1])
        if resp:
            raise SimulatorError(f"verilator-axi: the write of register 0x{offset:03x} "
                                 f"answered BRESP {resp:02b}")

    async def send(self, data: bytes) -> None:
        self._pending.append(f"send {data.hex()}")

    async def recv(self) -> bytes:
        return bytes.fromhex(self._ask(f"recv {self.timeout_cycles}").split()[1])

    async def wait_irq(self, timeout_s: float) -> bool:
        # Simulated time: the irq line within the cycle budget, not within wall seconds.
        return self._ask(f"irq {self.timeout_cycles}") == "irq 1"

    @staticmethod
    def check_knobs(idle: float, backpressure: float) -> None:
        """Refuse a stall probability outside ``[0, 1)`` (1 would stall forever)."""
        for name, p in (("idle", idle), ("backpressure", backpressure)):
            if isinstance(p, bool) or not isinstance(p, (int, float)) or not 0 <= p < 1:
                raise InputError(f"{name} must be in [0, 1), not {p!r}")

    def knobs(self, idle: float, backpressure: float, seed: int) -> None:
        """TVALID pauses on the tokens and TREADY pauses on the actions (probabilities per
        cycle; the bench's LFSR seeded with ``seed``)."""
        self.check_knobs(idle, backpressure)
        self._ask(f"knobs {round(256 * idle)} {round(256 * backpressure)} "
                             f"{int(seed)}")


def _register_transport() -> None:
    """Make :class:`SocketTransport` a :class:`~spinal_hw.shell.driver.Transport`: registered
    rather than inherited, so that importing this module (every command line lists the
    backends) does not import the shell package (Amaranth, 0.1 s) before a session opens."""
    from spinal_hw.shell.driver import Transport

    Transport.register(SocketTransport)


@register_backend
class AxiVerilatorBackend(Backend):
    """The AXI shell on Verilator through the host driver; see the module docstring.

    Parameters
    ----------
    artifact, array
        As for :class:`~quantize.backends.Backend`.
    persistent, capacity
        The options of the other RTL backends (:class:`sim.backends.RTLBackend`), accepted
        so that one call opens any of them: the bench is always one process per backend,
        and it streams any number of inferences per call.
    timeout_s, work_dir, optimize, keep_build, waves
        Those of :class:`AxiSession`.
    idle, backpressure, seed
        Stall probabilities per cycle of the token and action streams
        (:meth:`SocketTransport.knobs`).
    """

    name = "verilator-axi"
    rtl = True

    def __init__(self, artifact: Artifact, *, array: ArrayConfig | None = None,
                 persistent: bool = True, capacity: int = 16, timeout_s: float = 600.0,
                 work_dir=None, optimize: bool = True, keep_build: bool = False,
                 waves: str | Path | None = None, idle: float = 0.0,
                 backpressure: float = 0.0, seed: int = 1, **options):
        super().__init__(artifact, array=array, **options)
        from spinal_hw.shell.driver import SpinalDriver, load_regmap

        from .verilog_backend import timeout_cycles

        _register_transport()
        SocketTransport.check_knobs(idle, backpressure)
        self.session = AxiSession(artifact, array=array, timeout_s=timeout_s,
                                  work_dir=work_dir, optimize=optimize, keep_build=keep_build,
                                  waves=waves)
        try:
            par = self.session.info["parameters"]
            self.transport = SocketTransport(
                self.session, int(timeout_cycles(self.session.info, par["rows"], 1)))
            self.transport.knobs(idle, backpressure, seed)
            self._loop = asyncio.new_event_loop()
            self.driver = self._sync(SpinalDriver.open(self.transport,
                                                       load_regmap(self.session.design)))
            if par["external_weights"]:
                self._attach_memory(par)
        except BaseException:
            self.close()
            raise

    def _sync(self, coro):
        return self._loop.run_until_complete(coro)

    def _attach_memory(self, par: dict[str, Any]) -> None:
        """External weights: the bench's memory holds ``mem/weights_ext.hex`` at
        :data:`WEIGHT_BASE`, which the driver writes to the shell, answering each burst
        ``array.external_latency - AxiReadMaster.LATENCY`` cycles after its address: the
        shell then takes a row's first beat ``external_latency`` cycles after the core asked
        for it, as the bare core's harness memory gives it, so the cycles are the bare
        core's and the cycle model's (:mod:`spinal_hw.cycle_model`)."""
        from spinal_hw.shell.axi_master import AxiReadMaster

        latency = par["external_latency"] - AxiReadMaster.LATENCY
        self._sync(self.driver.set_weight_base(WEIGHT_BASE))
        self.transport._ask(f"axiram {WEIGHT_BASE:x} {latency} mem/weights_ext.hex")

    def run_words(self, xq: np.ndarray) -> RTLRun:
        """Input words ``xq [N, T, d_in]`` through the driver: the actions and every counter
        of each inference, as the bare simulators' readout."""
        actions, counters = self._sync(self.driver.run(xq, counters=True))
        return RTLRun(actions, counters)

    def _infer(self, latents: np.ndarray) -> Result:
        xq, clipped = self.golden.quantize_input(latents)
        return _result(self.golden, [self.run_words(xq)], clipped)

    def close(self) -> None:
        loop = getattr(self, "_loop", None)
        if loop is not None:
            loop.close()
            self._loop = None
        session = getattr(self, "session", None)
        if session is not None:
            session.close()
            self.save_file = session.save_file
            self.session = None


def run_axi(artifact: Artifact, xq: np.ndarray, array: ArrayConfig | None = None, *,
            waves: str | Path | None = None, keep_build: bool = False,
            timeout_s: float = 600.0, work_dir: str | Path | None = None,
            optimize: bool = True, idle: float = 0.0, backpressure: float = 0.0,
            seed: int = 1) -> RTLRun:
    """Input words ``xq [N, T, d_in]`` through the shell in one session
    (:func:`sim.backends.run_rtl` for ``verilator-axi``); with ``waves`` the waveform and
    its GTKWave save file are written when the session ends."""
    with AxiVerilatorBackend(artifact, array=array, waves=waves, keep_build=keep_build,
                             timeout_s=timeout_s, work_dir=work_dir, optimize=optimize,
                             idle=idle, backpressure=backpressure, seed=seed) as backend:
        return backend.run_words(xq)
