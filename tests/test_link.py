"""The simulator link (:mod:`sim.link`): a process that connects gets its requests in order
and its answers come back per batch; one that exits before connecting, dies or goes silent
is one :class:`SimulatorError` naming the request and its log; closing removes the socket."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from sim.link import SimulatorLink
from spinal_hw.errors import SimulatorError

#: A stand-in simulator: connects to argv[1], answers each line with "ok <line>" (a line
#: "hang" is never answered, "die" exits at once), "quit" ends it.
FAKE = """
import socket, sys
if sys.argv[2] == "early":
    print("ERROR: no licence"); sys.exit(3)
s = socket.socket(socket.AF_UNIX); s.connect(sys.argv[1]); buf = b""
while True:
    chunk = s.recv(4096)
    if not chunk: break
    buf += chunk
    while b"\\n" in buf:
        line, buf = buf.split(b"\\n", 1)
        line = line.decode()
        if line == "quit": sys.exit(0)
        if line == "die": print("ERROR: segfault", flush=True); sys.exit(4)
        if line != "hang": s.sendall(f"ok {line}\\n".encode())
"""


class FakeProcess:
    def __init__(self, path: str, mode: str, log: Path):
        self.log = log
        self._fh = log.open("w")
        self._proc = subprocess.Popen([sys.executable, "-c", FAKE, path, mode],
                                      stdout=self._fh, stderr=subprocess.STDOUT)

    def alive(self) -> bool:
        return self._proc.poll() is None

    def last_error(self) -> str:
        self._fh.flush()
        lines = [ln for ln in self.log.read_text().splitlines() if "ERROR" in ln]
        return lines[-1] if lines else ""

    def wait(self, timeout_s: float) -> int:
        return self._proc.wait(timeout_s)

    def kill(self) -> None:
        self._proc.kill()
        self._proc.wait()


def test_requests_are_answered_in_order_and_close_removes_the_socket(tmp_path):
    link = SimulatorLink("fake", timeout_s=20)
    process = FakeProcess(link.path, "serve", tmp_path / "log")
    link.connect(process)
    assert link.connected
    assert link.exchange(["a 1", "b 2", "c"], request=1) == ["ok a 1", "ok b 2", "ok c"]
    assert link.exchange(["d"], request=2) == ["ok d"]
    folder = link.socket_dir
    link.close()
    assert not link.connected and not folder.exists() and not process.alive()
    link.close()


def test_a_simulator_that_exits_before_connecting_names_its_error_and_log(tmp_path):
    link = SimulatorLink("fake", timeout_s=20)
    try:
        with pytest.raises(SimulatorError) as err:
            link.connect(FakeProcess(link.path, "early", tmp_path / "log"))
    finally:
        link.close()
    assert str(err.value) == (f"fake session: the simulator exited before it connected "
                              f"(ERROR: no licence; log: {tmp_path / 'log'})")


def test_a_simulator_dying_mid_request_names_the_request(tmp_path):
    link = SimulatorLink("fake", timeout_s=20)
    try:
        link.connect(FakeProcess(link.path, "serve", tmp_path / "log"))
        with pytest.raises(SimulatorError, match=r"^fake session: the simulator (died during|"
                                                 r"closed the connection during) request 7 "
                                                 r"\(ERROR: segfault; log: "):
            link.exchange(["x", "die"], request=7)
    finally:
        link.close()


def test_a_silent_simulator_times_out_naming_the_request(tmp_path):
    link = SimulatorLink("fake", timeout_s=1.0)
    try:
        link.connect(FakeProcess(link.path, "serve", tmp_path / "log"))
        with pytest.raises(SimulatorError, match=r"^fake session: request 3 got no answer "
                                                 r"within 1 s \(log: "):
            link.exchange(["hang"], request=3)
    finally:
        link.close()
