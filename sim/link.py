"""The line protocol between this process and a simulator that connects back over a Unix socket.

A session (:class:`sim.session.RTLSession` for the bare core, :class:`sim.axi_backend.AxiSession`
for the AXI shell) starts a simulator process that connects to the socket of a
:class:`SimulatorLink` and then answers each request line with one line; ``quit`` ends it. What
the lines mean is the session's; the link owns the socket, the waits and what a dead or silent
simulator looks like to the user (one :class:`~spinal_hw.errors.SimulatorError` naming the
request and the simulator's log).
"""

from __future__ import annotations

import contextlib
import shutil
import socket
import tempfile
import time
from pathlib import Path
from typing import Protocol

from spinal_hw.errors import SimulatorError

__all__ = ["SimulatorLink", "SimulatorProcess"]

#: Seconds between checks that the simulator is still alive while waiting on it.
_POLL_S = 0.2


class SimulatorProcess(Protocol):
    """What the link needs of a started simulator (:class:`sim.runner.Running`,
    :class:`sim.compiled.Process`)."""

    log: Path

    def alive(self) -> bool: ...

    def last_error(self) -> str: ...

    def wait(self, timeout_s: float) -> object: ...

    def kill(self) -> None: ...


class SimulatorLink:
    """A listening Unix socket for one simulator process, and the request/answer lines over it.

    Parameters
    ----------
    name : str
        The session's name in messages (``verilator``, ``verilator-axi``).
    timeout_s : float
        The longest wait for the simulator to connect, and for each batch of answers.

    Attributes
    ----------
    path : str
        The socket the simulator must connect to (in its own short ``/tmp`` folder: a Unix
        socket path must stay within 108 bytes).
    socket_dir : Path or None
        That folder, removed by :meth:`close`.
    process : SimulatorProcess or None
        The simulator, once :meth:`connect` has been given it.
    """

    def __init__(self, name: str, timeout_s: float):
        self.name, self.timeout_s = name, float(timeout_s)
        self.process: SimulatorProcess | None = None
        self._conn: socket.socket | None = None
        self._buffer = b""
        self.socket_dir: Path | None = Path(tempfile.mkdtemp(prefix="spinal-sock-", dir="/tmp"))
        self.path = str(self.socket_dir / "s")
        self._server: socket.socket | None = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        self._server.bind(self.path)
        self._server.listen(1)
        self._server.settimeout(_POLL_S)

    @property
    def connected(self) -> bool:
        """Whether the simulator is connected and the link not closed."""
        return self._conn is not None

    def connect(self, process: SimulatorProcess) -> None:
        """Wait for ``process`` to connect (it was started with :attr:`path`)."""
        self.process = process
        end = time.monotonic() + self.timeout_s
        while True:
            try:
                self._conn, _ = self._server.accept()
                self._conn.settimeout(_POLL_S)
                return
            except TimeoutError:
                pass
            if not process.alive():
                raise self.died("exited before it connected")
            if time.monotonic() > end:
                raise SimulatorError(f"{self.name} session: the simulator did not connect "
                                     f"within {self.timeout_s:g} s (log: {process.log})")

    def died(self, what: str) -> SimulatorError:
        """The error of a simulator that ``what`` (its last error line and its log named)."""
        detail = self.process.last_error()
        return SimulatorError(f"{self.name} session: the simulator {what} "
                              f"({detail or 'no output'}; log: {self.process.log})")

    def exchange(self, lines: list[str], request: int) -> list[str]:
        """Send ``lines`` in one write (the simulator serves them in order) and return their
        answer lines; ``request`` numbers the batch in messages.

        Raises
        ------
        SimulatorError
            The simulator gone, dying, closing the connection, or not answering within
            ``timeout_s``.
        """
        try:
            self._conn.sendall("".join(f"{line}\n" for line in lines).encode())
        except OSError:
            raise self.died(f"was gone at request {request}") from None
        end = time.monotonic() + self.timeout_s
        while self._buffer.count(b"\n") < len(lines):
            try:
                chunk = self._conn.recv(1 << 16)
            except TimeoutError:
                if not self.process.alive():
                    raise self.died(f"died during request {request}") from None
                if time.monotonic() > end:
                    raise SimulatorError(
                        f"{self.name} session: request {request} got no answer within "
                        f"{self.timeout_s:g} s (log: {self.process.log})") from None
                continue
            except OSError:
                # A simulator killed mid-request may reset the socket instead of closing it.
                raise self.died(f"died during request {request}") from None
            if not chunk:
                raise self.died(f"closed the connection during request {request}")
            self._buffer += chunk
        *answers, self._buffer = self._buffer.split(b"\n", len(lines))
        return [a.decode() for a in answers]

    def close(self) -> None:
        """Ask the simulator to quit, wait briefly, kill it if it does not; remove the socket.
        Idempotent."""
        if self._conn is not None:
            with contextlib.suppress(OSError):
                self._conn.sendall(b"quit\n")
            self._conn.close()
            self._conn = None
        if self.process is not None:
            with contextlib.suppress(SimulatorError):
                self.process.wait(timeout_s=10.0)
            if self.process.alive():
                self.process.kill()
        if self._server is not None:
            self._server.close()
            self._server = None
        if self.socket_dir is not None:
            shutil.rmtree(self.socket_dir, ignore_errors=True)
            self.socket_dir = None
