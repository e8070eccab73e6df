"""The ``spinal-hw`` command line: one parser over the command groups, and ``main``.

Every sub-command is a :class:`~spinal_hw.cli.options.Command` of one group module
(:mod:`.numerics`, :mod:`.hardware`, :mod:`.explore`, :mod:`.policy`, :mod:`.caches`) with
its own ``add_arguments`` and ``run``; its logic is library code. Every sub-command reads the same
:class:`~spinal_hw.config.Config`; user errors are one line on stderr and exit status 2
(see :mod:`spinal_hw.errors`), internal errors one line and exit status 3 (the traceback
under ``--debug`` or ``SPINAL_HW_DEBUG``), and 1 means it ran but was not bit-exact; Ctrl-C
is 130 and SIGTERM 143, each after the same clean-up; a reader that closed stdout early
(``| head``) is 141 and no message.
"""

from __future__ import annotations

import argparse
import contextlib
import sys

from ..errors import SpinalError, one_line
from . import caches, explore, hardware, numerics, policy
from .options import (
    DEFAULT_CONFIG,
    DEFAULT_DATASET,
    DEFAULT_POLICY,
    EXIT_BAD_INPUT,
    EXIT_INTERNAL,
    Parser,
)

__all__ = ["COMMANDS", "DEBUG_ENV", "DEFAULT_CONFIG", "DEFAULT_DATASET", "DEFAULT_POLICY",
           "EXIT_BAD_INPUT", "EXIT_INTERNAL", "EXIT_PIPE", "build_parser", "main"]

#: The exit status when stdout's reader closed it early (``| head``): 128 + SIGPIPE, as a
#: shell reports a command that signal ended.
EXIT_PIPE = 141

#: Set to any non-empty value for the traceback of an internal error (as ``--debug``).
DEBUG_ENV = "SPINAL_HW_DEBUG"

#: Every command, in the order of ``spinal-hw --help``.
COMMANDS = (*numerics.COMMANDS[:4], *hardware.COMMANDS, *explore.COMMANDS, *policy.COMMANDS,
            *numerics.COMMANDS[4:], *caches.COMMANDS)


def build_parser() -> argparse.ArgumentParser:
    """The parser of every command in :data:`COMMANDS`."""
    from .. import __version__

    parser = Parser(
        prog="spinal-hw",
        description="Co-design toolkit for the NeuroVLA spinal SNN processor: quantise a "
                    "trained spinal network to fixed point, generate its accelerator's "
                    "Verilog, verify float, golden model and RTL against each other, estimate "
                    "resources and energy, size the array, and co-simulate the whole policy "
                    "on recorded episodes. Exit status: 0 agreed, 1 not bit-exact, 2 bad "
                    "input, 3 an internal error.")
    parser.add_argument("--version", action="version", version=f"spinal-hw {__version__}")
    parser.add_argument("--debug", action="store_true",
                        help=f"show the traceback of an internal error (or set {DEBUG_ENV}=1)")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for command in COMMANDS:
        p = sub.add_parser(command.name, help=command.help, description=command.description)
        command.add_arguments(p)
        p.set_defaults(func=command.run)
    return parser


def _os_error_line(err: OSError) -> str:
    """``PATH: reason`` for an operating-system error (unwritable path, full disk, ...)."""
    reason = err.strerror or type(err).__name__
    names = [n for n in (err.filename, err.filename2) if n is not None]
    return f"{': '.join(str(n) for n in names)}: {reason}" if names else one_line(err)


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    # Python's default format takes two lines (the location, then the source line); a
    # warning a user is meant to read is one line naming the command.
    print(f"spinal-hw: warning: {one_line(message)}", file=sys.stderr)


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where the command runs: the same unwinding as Ctrl-C (the atomic
    writers drop their scratch files, a pool kills its tools), then exit status 143."""


@contextlib.contextmanager
def _sigterm_unwinds():
    """SIGTERM raises :class:`Terminated` while the command runs. Its default action ends
    the process at once, leaving synthesis scratch directories in the cache and the tools a
    local pool started running; a batch scheduler's time limit (Slurm, PBS) sends it."""
    import signal

    def terminated(signum, frame):
        raise Terminated

    try:
        previous = signal.signal(signal.SIGTERM, terminated)
    except ValueError:  # not the main thread (a command run from a test's thread)
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def main(argv: list[str] | None = None) -> int:
    """Run one command; see the module docstring for the exit statuses."""
    import os
    import warnings

    args = build_parser().parse_args(argv)
    # SPINAL_HW_DEBUG=0 (or empty) is off: bool('0') turned the tracebacks on.
    debug = args.debug or os.environ.get(DEBUG_ENV, "").strip().lower() not in (
        "", "0", "false", "no", "off")
    prefix = f"spinal-hw {args.command}"
    with warnings.catch_warnings(), _sigterm_unwinds():
        if not debug:
            warnings.showwarning = _show_warning
        try:
            status = args.func(args)
            # Flushed here rather than at exit, so that a reader that went away (`| head`)
            # is seen below, not by the interpreter's shutdown (exit 120 and a traceback).
            sys.stdout.flush()
            return status
        except SpinalError as err:
            print(f"{prefix}: error: {one_line(err)}", file=sys.stderr)
            return EXIT_BAD_INPUT
        except OSError as err:
            if isinstance(err, BrokenPipeError) and _reader_gone():
                # The reader of stdout has what it wanted and closed it: not an error of
                # the input, so no message, and the status a shell gives SIGPIPE.
                _stdout_to_devnull()
                return EXIT_PIPE
            # An output the operating system refuses (read-only file system, /proc, a full
            # disk) or an input it cannot read: the user's path, not a bug of the tool.
            print(f"{prefix}: error: {_os_error_line(err)}", file=sys.stderr)
            return EXIT_BAD_INPUT
        except UnicodeDecodeError as err:
            print(f"{prefix}: error: an input file is not UTF-8 text ({one_line(err)})",
                  file=sys.stderr)
            return EXIT_BAD_INPUT
        except MemoryError as err:
            # A count or size the user asked for (-n, --vectors, an image side) that this
            # machine cannot hold: their input, reported before anything is written.
            print(f"{prefix}: error: not enough memory for this input ({one_line(err)}); "
                  f"ask for fewer sequences, vectors or steps", file=sys.stderr)
            return EXIT_BAD_INPUT
        except RuntimeError as err:
            if not _torch_out_of_memory(err):
                return _internal_error(err, prefix, debug)
            # torch's CPU allocator raises a RuntimeError, not a MemoryError, for a network
            # the config makes too large (network.hidden: 100000: a 40 GB weight).
            print(f"{prefix}: error: not enough memory for this input ({_allocation(err)}); "
                  f"give a smaller network or fewer sequences, vectors or steps",
                  file=sys.stderr)
            return EXIT_BAD_INPUT
        except Terminated:
            print(f"{prefix}: terminated", file=sys.stderr)
            return 143
        except KeyboardInterrupt:
            print(f"{prefix}: interrupted", file=sys.stderr)
            return 130
        except Exception as err:
            return _internal_error(err, prefix, debug)


def _reader_gone() -> bool:
    """Whether stdout is a pipe or socket whose reader closed it (a broken pipe raised by
    a simulator's socket is not: that is an error to report)."""
    import select

    try:
        fd = sys.stdout.fileno()
    except (AttributeError, ValueError, OSError):
        return False
    poll = select.poll()
    poll.register(fd, select.POLLOUT)
    return any(events & (select.POLLERR | select.POLLHUP) for _, events in poll.poll(0))


def _stdout_to_devnull() -> None:
    """Point stdout at /dev/null, so that what is still buffered goes nowhere at exit."""
    import os

    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())
    os.close(devnull)


def _internal_error(err: Exception, prefix: str, debug: bool) -> int:
    """A bug of the tool: one line, or (``debug``) the traceback of ``err`` re-raised."""
    if debug:
        raise err
    print(f"{prefix}: internal error: {type(err).__name__}: {one_line(str(err))} "
          f"(a bug in spinal-hw; --debug or {DEBUG_ENV}=1 shows the traceback)",
          file=sys.stderr)
    return EXIT_INTERNAL


#: What torch's CPU allocator says when an allocation fails (c10's alloc_cpu.cpp).
_TORCH_OOM = "DefaultCPUAllocator: can't allocate memory"


def _torch_out_of_memory(err: RuntimeError) -> bool:
    return _TORCH_OOM in str(err)


def _allocation(err: RuntimeError) -> str:
    """The part of torch's message that says how much it asked for."""
    text = one_line(str(err))
    start = text.find("you tried to allocate")
    return text[start:].split(". ")[0] if start >= 0 else text


if __name__ == "__main__":
    sys.exit(main())
