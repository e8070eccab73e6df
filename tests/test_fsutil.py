"""Atomic writes (spinal_hw.fsutil): what may be replaced, what never is, and what a killed
run leaves behind."""

from __future__ import annotations

import contextlib
import errno
import json
import os
import resource
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from spinal_hw import fsutil
from spinal_hw.errors import OutputError, SpinalError
from spinal_hw.fsutil import (
    atomic_directory,
    atomic_file,
    check_output_dir,
    remove_stale,
)


def _owned(path):
    return (path / "made.txt").is_file()


def _fill(root):
    (root / "made.txt").write_text("new")


def _write(out, force=False):
    return atomic_directory(out, _fill, owned=_owned, force=force, what="a test output")


def _names(directory):
    return sorted(p.name for p in directory.iterdir())


@pytest.fixture()
def dead_pid():
    """The PID of a process that has exited (and been reaped)."""
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


@pytest.fixture()
def live_pid():
    proc = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    yield proc.pid
    proc.kill()
    proc.wait()


def test_a_foreign_directory_is_refused_untouched(tmp_path):
    out = tmp_path / "d"
    out.mkdir()
    (out / "notes.txt").write_text("keep me")
    called = []
    with pytest.raises(OutputError, match=r"d: exists and is not a test output; refusing to "
                                          r"replace it \(pass --force"):
        atomic_directory(out, called.append, owned=_owned, what="a test output")
    assert not called, "refused before fill ran"
    assert (out / "notes.txt").read_text() == "keep me"
    assert _names(tmp_path) == ["d"]
    with pytest.raises(OutputError):
        check_output_dir(out, owned=_owned)
    assert issubclass(OutputError, SpinalError)


def test_force_replaces_a_foreign_directory(tmp_path):
    out = tmp_path / "d"
    out.mkdir()
    (out / "notes.txt").write_text("old")
    assert _write(out, force=True) == out
    assert _names(out) == ["made.txt"]
    assert _names(tmp_path) == ["d"], "no .d.old-PID left"


def test_an_owned_or_empty_directory_is_replaced(tmp_path):
    out = tmp_path / "d"
    out.mkdir()
    _write(out)
    (out / "made.txt").write_text("previous run")
    (out / "extra.txt").write_text("previous run")
    _write(out)
    assert _names(out) == ["made.txt"] and (out / "made.txt").read_text() == "new"
    assert _names(tmp_path) == ["d"]


def test_a_regular_file_is_never_replaced_by_a_directory(tmp_path):
    out = tmp_path / "f"
    out.write_text("precious")
    for force in (False, True):
        with pytest.raises(OutputError, match="f: exists and is not a directory; a file is "
                                              "never replaced by a directory"):
            _write(out, force=force)
    assert out.read_text() == "precious"
    assert _names(tmp_path) == ["f"]


def test_the_working_directory_and_its_parents_are_never_replaced(tmp_path, monkeypatch):
    here = tmp_path / "a" / "b"
    here.mkdir(parents=True)
    _fill(here)
    monkeypatch.chdir(here)
    for out in (".", "..", str(tmp_path)):
        with pytest.raises(OutputError, match="is the working directory or contains it"):
            _write(out, force=True)
    assert _names(here) == ["made.txt"] and _names(tmp_path) == ["a"]


def test_an_output_that_is_or_holds_an_input_is_refused_even_with_force(tmp_path):
    """`quantize out/ckpt.pt -o out`, `init --config c.yaml -o c.yaml --force`: replacing
    the output would delete the input being read."""
    out = tmp_path / "out"
    out.mkdir()
    (out / "made.txt").write_text("old")  # ours: replaced without force...
    (out / "ckpt.pt").write_text("the input")
    link = tmp_path / "link"
    link.symlink_to(out / "ckpt.pt")
    for inputs in ([out / "ckpt.pt"], [None, link], [out]):
        for force in (False, True):
            with pytest.raises(OutputError, match=r"out: is or holds the input .*; refusing "):
                atomic_directory(out, _fill, owned=_owned, force=force, inputs=inputs)
            with pytest.raises(OutputError, match="is or holds the input"):
                check_output_dir(out, owned=_owned, force=force, inputs=inputs)
        with pytest.raises(OutputError, match="is or holds the input"):
            fsutil.check_inputs(out, inputs)
    assert (out / "ckpt.pt").read_text() == "the input" and _names(out) == ["ckpt.pt",
                                                                           "made.txt"]
    config = tmp_path / "c.yaml"
    config.write_text("network: {}")
    for force in (False, True):
        with pytest.raises(OutputError, match=r"c\.yaml: is or holds the input"):
            atomic_file(config, lambda tmp: tmp.write_text("x"), force=force, inputs=[config])
        with pytest.raises(OutputError, match="is or holds the input"):
            fsutil.check_output_file(config, force=force, inputs=[config])
    assert config.read_text() == "network: {}"
    # Inputs elsewhere (beside the output, or above it) do not stop a write.
    atomic_directory(out, _fill, owned=_owned, inputs=[config, tmp_path / "out2", tmp_path])
    assert _names(out) == ["made.txt"]


def test_a_symlink_loop_is_a_one_line_refusal_as_output_and_ignored_as_input(tmp_path):
    """Path.resolve raises RuntimeError on a loop (Python 3.11): an internal error, exit 3."""
    (tmp_path / "a").symlink_to(tmp_path / "b")
    (tmp_path / "b").symlink_to(tmp_path / "a")
    loop = tmp_path / "a"
    with pytest.raises(OutputError, match=r"a: cannot resolve the path \(a symbolic link "
                                          r"loop\)"):
        atomic_file(loop, lambda tmp: tmp.write_text("x"))
    with pytest.raises(OutputError, match="a symbolic link loop"):
        check_output_dir(loop, owned=_owned)
    # An input that loops is its reader's to report; the output beside it is written.
    out = tmp_path / "out.txt"
    atomic_file(out, lambda tmp: tmp.write_text("x"), inputs=[loop])
    assert out.read_text() == "x"


def test_a_file_output_named_with_a_trailing_slash_is_refused(tmp_path):
    """`latents -o newdir/` wrote a file called newdir: the slash says a directory."""
    for out in (f"{tmp_path}/newdir/", f"{tmp_path}/newdir/."):
        with pytest.raises(OutputError, match=r"newdir/\.?: names a directory \(ends in "):
            atomic_file(out, lambda tmp: tmp.write_text("x"))
        with pytest.raises(OutputError, match="names a directory"):
            fsutil.check_output_file(out)
    assert not list(tmp_path.iterdir())
    atomic_directory(f"{tmp_path}/newdir/", _fill, owned=_owned)  # a directory may
    assert _names(tmp_path / "newdir") == ["made.txt"]


def test_a_link_is_followed_and_stays_valid(tmp_path):
    real = tmp_path / "real"
    real.mkdir()
    (real / "notes.txt").write_text("keep")
    link = tmp_path / "link"
    link.symlink_to(real)
    with pytest.raises(OutputError, match=r"link \(.*real\): exists and is not"):
        _write(link)
    _fill(real)
    assert _write(link) == real
    assert link.is_symlink() and _names(link) == ["made.txt"]


def test_a_dangling_link_into_a_missing_directory_is_refused(tmp_path):
    """`-o dangling-link` wrote through the link and made the target's missing folders
    (/nonexistent/...): a link says where the output goes, not that folders may be made
    there. A link to a missing file in an existing folder is still followed."""
    link = tmp_path / "link"
    link.symlink_to(tmp_path / "gone" / "deeper" / "x.npy")
    message = r"link: is a symbolic link to .*gone/deeper/x\.npy, whose folder does not exist"
    for write in (lambda: atomic_file(link, lambda t: t.write_text("x")),
                  lambda: atomic_directory(link, _fill, owned=_owned, force=True),
                  lambda: fsutil.check_output_file(link, force=True),
                  lambda: check_output_dir(link, owned=_owned)):
        with pytest.raises(OutputError, match=message):
            write()
    assert _names(tmp_path) == ["link"] and link.is_symlink()
    (tmp_path / "gone" / "deeper").mkdir(parents=True)
    atomic_file(link, lambda t: t.write_text("x"))
    assert link.is_symlink() and (tmp_path / "gone" / "deeper" / "x.npy").read_text() == "x"


def test_a_failed_fill_leaves_the_previous_directory(tmp_path):
    out = tmp_path / "d"
    out.mkdir()
    (out / "made.txt").write_text("previous")

    def fill(root):
        (root / "half.txt").write_text("partial")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError, match="disk full"):
        atomic_directory(out, fill, owned=_owned)
    assert _names(tmp_path) == ["d"]
    assert (out / "made.txt").read_text() == "previous" and _names(out) == ["made.txt"]


def test_something_that_appears_during_fill_is_not_replaced(tmp_path):
    out = tmp_path / "d"

    def fill(root):
        out.mkdir()
        (out / "notes.txt").write_text("someone else's")
        _fill(root)

    with pytest.raises(OutputError, match="exists and is not"):
        atomic_directory(out, fill, owned=_owned)
    assert _names(out) == ["notes.txt"] and _names(tmp_path) == ["d"]


def test_stale_siblings_of_dead_pids_go_and_live_ones_stay(tmp_path, dead_pid, live_pid):
    out = tmp_path / "d"
    out.mkdir()
    for name in (f".d.tmp-{dead_pid}", f".d.old-{dead_pid}", f".d.tmp-{live_pid}",
                 f".other.tmp-{dead_pid}"):
        (tmp_path / name).mkdir()
        (tmp_path / name / "x").write_text("x")
    _write(out)
    assert _names(tmp_path) == sorted([f".d.tmp-{live_pid}", f".other.tmp-{dead_pid}", "d"])


def test_a_swap_killed_half_way_gets_the_previous_output_back(tmp_path, dead_pid):
    out = tmp_path / "d"
    old, tmp = tmp_path / f".d.old-{dead_pid}", tmp_path / f".d.tmp-{dead_pid}"
    old.mkdir()
    (old / "made.txt").write_text("previous")
    tmp.mkdir()
    assert remove_stale(out) == [tmp]
    assert _names(tmp_path) == ["d"] and (out / "made.txt").read_text() == "previous"


def test_atomic_file_keeps_the_suffix_and_leaves_no_sibling(tmp_path, dead_pid):
    out = tmp_path / "x.npy"
    (tmp_path / f".x.npy.tmp-{dead_pid}.npy").write_bytes(b"half")
    seen = []

    def write(tmp):
        seen.append(tmp.name)
        np.save(tmp, np.arange(3))

    assert atomic_file(out, write) == out
    assert seen == [f".x.npy.tmp-{os.getpid()}.npy"]
    assert np.array_equal(np.load(out), np.arange(3))
    assert _names(tmp_path) == ["x.npy"]


def test_atomic_file_refuses_directories_special_and_foreign_files(tmp_path):
    (tmp_path / "dir").mkdir()
    for force in (False, True):
        with pytest.raises(OutputError, match="dir: is a directory; a directory is never "
                                              "replaced by a file"):
            atomic_file(tmp_path / "dir", lambda t: t.write_text("x"), force=force)
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    with pytest.raises(OutputError, match="fifo: exists and is not a regular file"):
        atomic_file(fifo, lambda t: t.write_text("x"), force=True)
    mine = tmp_path / "r.txt"
    mine.write_text("not ours")

    def ours(path):
        return path.read_text().startswith("ours")

    with pytest.raises(OutputError, match=r"r\.txt: exists and is not a result; refusing.*"
                                          r"--force"):
        atomic_file(mine, lambda t: t.write_text("ours"), owned=ours, what="a result")
    assert mine.read_text() == "not ours"
    atomic_file(mine, lambda t: t.write_text("ours"), owned=ours, force=True)
    atomic_file(mine, lambda t: t.write_text("ours again"), owned=ours)
    assert mine.read_text() == "ours again"
    assert _names(tmp_path) == ["dir", "fifo", "r.txt"]


def test_an_unprovable_format_replaces_an_existing_file_only_with_force(tmp_path):
    """`init`/`latents -o` replaced any checkpoint or .npy (a trained policy): their formats
    record nothing of what wrote them, so no existing file is provably theirs."""
    out = tmp_path / "x.npy"
    out.write_bytes(b"\x93NUMPY someone's array")
    for check in (lambda: fsutil.check_output_file(out, owned=fsutil.unprovable,
                                                   what="an .npy array"),
                  lambda: atomic_file(out, lambda t: t.write_text("new"),
                                      owned=fsutil.unprovable, what="an .npy array")):
        with pytest.raises(OutputError, match=r"x\.npy: exists, and an \.npy array records "
                                              r"nothing of what wrote it; .*--force"):
            check()
    assert out.read_bytes() == b"\x93NUMPY someone's array"
    atomic_file(out, lambda t: t.write_text("new"), owned=fsutil.unprovable, force=True)
    assert out.read_text() == "new" and _names(tmp_path) == ["x.npy"]
    atomic_file(tmp_path / "y.npy", lambda t: t.write_text("y"), owned=fsutil.unprovable)


def test_a_failed_file_write_leaves_the_previous_file(tmp_path):
    out = tmp_path / "r.npz"
    out.write_bytes(b"previous")

    def write(tmp):
        tmp.write_bytes(b"half")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        atomic_file(out, write)
    assert out.read_bytes() == b"previous" and _names(tmp_path) == ["r.npz"]
    with pytest.raises(RuntimeError, match="did not write"):
        atomic_file(out, lambda tmp: None)
    assert out.read_bytes() == b"previous"


def test_cached_directory_makes_an_entry_once_and_serves_it_after(tmp_path):
    calls = []

    def make(d):
        calls.append(d)
        d.mkdir()
        (d / "info.json").write_text("{}")

    first = fsutil.cached_directory(tmp_path, "k", "info.json", make)
    again = fsutil.cached_directory(tmp_path, "k", "info.json", make)
    assert first == again == tmp_path / "k" and len(calls) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["k"]


def test_cached_directory_leaves_nothing_when_make_fails(tmp_path):
    def make(d):
        d.mkdir()
        (d / "half").write_text("")
        raise RuntimeError("generator failed")

    with pytest.raises(RuntimeError, match="generator failed"):
        fsutil.cached_directory(tmp_path, "k", "info.json", make)
    assert list(tmp_path.iterdir()) == []


def test_cached_directory_keeps_the_entry_of_a_process_that_finished_first(tmp_path):
    def make(d):
        # Another process renames its complete entry into place while this one writes.
        (tmp_path / "k").mkdir()
        (tmp_path / "k" / "info.json").write_text("theirs")
        d.mkdir()
        (d / "info.json").write_text("mine")
        (d / "more").write_text("")

    out = fsutil.cached_directory(tmp_path, "k", "info.json", make)
    assert (out / "info.json").read_text() == "theirs"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["k"]


def test_cached_directory_does_not_serve_an_entry_without_its_marker(tmp_path):
    def make(d):
        d.mkdir()
        (d / "info.json").write_text("new")

    (tmp_path / "k").mkdir()
    out = fsutil.cached_directory(tmp_path, "k", "info.json", make)
    assert (out / "info.json").read_text() == "new"
    (tmp_path / "j").mkdir()
    (tmp_path / "j" / "stray").write_text("")
    with pytest.raises(OSError):
        fsutil.cached_directory(tmp_path, "j", "info.json", make)


def _artifact(root):
    """A directory the output checks take for an artifact: its manifest of that format."""
    from spinal_hw.paths import ARTIFACT_FORMAT, ARTIFACT_MANIFEST

    root.mkdir()
    (root / ARTIFACT_MANIFEST).write_text(f'{{"format": "{ARTIFACT_FORMAT}"}}\n')
    return root


def test_nothing_is_written_inside_an_artifact_directory(tmp_path):
    """A file or directory output inside an artifact directory, or one that is the artifact
    and not what the writer makes, is refused by every check and writer, force or not,
    nothing written; the artifact's own writer (its ``owned`` recognises it) replaces it,
    and a folder with a manifest.json of another format is no artifact."""
    from spinal_hw.paths import is_artifact_dir

    art = _artifact(tmp_path / "art")
    (art / "arrays").mkdir()
    calls = [lambda out: fsutil.check_output_file(out, force=True),
             lambda out: fsutil.check_writable(out),
             lambda out: atomic_file(out, lambda tmp: tmp.write_text("x"), force=True),
             lambda out: fsutil.atomic_save(out, lambda f: f.write(b"x"), force=True),
             lambda out: check_output_dir(out, owned=_owned, force=True),
             lambda out: _write(out, force=True)]
    for out in (art / "x.npy", art / "arrays" / "new" / "x.npy"):
        for call in calls:
            with pytest.raises(OutputError, match=f"{out}: is inside the artifact directory "
                                                  f"{art}, whose manifest"):
                call(out)
    for call in calls[-2:]:
        with pytest.raises(OutputError, match=f"{art}: is the artifact directory {art}"):
            call(art)
    assert _names(art) == ["arrays", "manifest.json"] and _names(art / "arrays") == []

    def rewrite(root):
        _artifact(root / "new")
        for item in (root / "new").iterdir():
            item.rename(root / item.name)
        (root / "new").rmdir()

    atomic_directory(art, rewrite, owned=is_artifact_dir)
    assert _names(art) == ["manifest.json"] and is_artifact_dir(art)
    (tmp_path / "web").mkdir()
    (tmp_path / "web" / "manifest.json").write_text('{"name": "an app"}')
    assert fsutil.check_output_file(tmp_path / "web" / "x.npy") == tmp_path / "web" / "x.npy"


# -- an output that does not fit ------------------------------------------------------------
def _disk_full(*args):
    """What Python's own file writes raise on a full disk: an errno, no file name."""
    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


def _wrapped_disk_full(*args):
    """What ``torch.save`` into a file object raises: its zip writer's ``RuntimeError``,
    the ``OSError`` of the failed write only its context."""
    err = RuntimeError("[enforce fail at inline_container.cc:672] . unexpected pos 704 vs 598")
    err.__context__ = OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    raise err


def _half_then(fail):
    """A writer that writes part of its output, then fails as ``fail`` does."""

    def write(target):
        if hasattr(target, "write"):
            target.write(b"half")
        elif target.is_dir():
            (target / "half.npy").write_bytes(b"half")
        else:
            target.write_bytes(b"half")
        fail()

    return write


def _writers(write):
    return {"file": lambda out: atomic_file(out, write),
            "save": lambda out: fsutil.atomic_save(out, write),
            "directory": lambda out: atomic_directory(out, write, owned=lambda _: True)}


@pytest.mark.parametrize("kind", ["file", "save", "directory"])
@pytest.mark.parametrize("fail, code", [(_disk_full, errno.ENOSPC),
                                        (_wrapped_disk_full, errno.ENOSPC),
                                        (lambda: _raise_errno(errno.EDQUOT), errno.EDQUOT),
                                        (lambda: _raise_errno(errno.EFBIG), errno.EFBIG)])
def test_an_output_that_does_not_fit_is_one_error_naming_it_and_leaves_nothing(
        tmp_path, kind, fail, code):
    """The errno decides, found on the error or among its causes; the output named is the
    one given (not the hidden sibling), and the folders made for it go again."""
    out = tmp_path / "new" / "deep" / ("out" if kind == "directory" else "x.npy")
    with pytest.raises(fsutil.NoRoomError) as caught:
        _writers(_half_then(fail))[kind](out)
    assert caught.value.code == code and caught.value.path == out
    assert str(caught.value).startswith(f"{out}: {os.strerror(code)} (")
    assert len(str(caught.value).splitlines()) == 1
    assert _names(tmp_path) == []


def _raise_errno(code):
    raise OSError(code, os.strerror(code))


@pytest.mark.parametrize("kind", ["file", "save", "directory"])
def test_a_full_disk_keeps_the_previous_output(tmp_path, kind):
    out = tmp_path / ("out" if kind == "directory" else "x.npy")
    _writers(_half_then(lambda: None))[kind](out)
    before = sorted(p.name for p in out.rglob("*")) if out.is_dir() else out.read_bytes()
    with pytest.raises(fsutil.NoRoomError):
        _writers(_half_then(_disk_full))[kind](out)
    assert _names(tmp_path) == [out.name]
    assert (sorted(p.name for p in out.rglob("*")) if out.is_dir() else out.read_bytes()) \
        == before


@pytest.mark.parametrize("kind", ["file", "save", "directory"])
def test_a_failure_with_room_left_stays_what_it_was(tmp_path, kind):
    """Without an errno, a failure while the file system has room and no file is at the
    size limit is not taken for a full disk: a bug stays a bug (exit 3 in the CLI)."""

    def bug():
        raise RuntimeError("a bug")

    def numpy_short():
        raise OSError("8192 requested and 6128 written")

    for fail, kind_of in ((bug, RuntimeError), (numpy_short, OSError)):
        with pytest.raises(kind_of) as caught:
            _writers(_half_then(fail))[kind](tmp_path / "new" / "x.npy")
        assert not isinstance(caught.value, SpinalError)
        assert _names(tmp_path) == []
    # Another errno on a file of the output is the refusal it was.
    with pytest.raises(OutputError, match=r"x.npy: cannot write here \(Permission denied\)"):
        _writers(_half_then(lambda: _raise_errno_on(errno.EACCES, tmp_path / "x.npy")))[kind](
            tmp_path / "x.npy")


def _raise_errno_on(code, path):
    raise OSError(code, os.strerror(code), str(path))


def test_a_full_disk_on_another_file_names_that_file(tmp_path):
    """An error that names a file outside the output (another writer's) is not the
    output's: it passes unchanged, with the name the CLI prints."""
    other = tmp_path / "elsewhere.bin"
    with pytest.raises(OSError) as caught:
        atomic_file(tmp_path / "x.npy",
                    _half_then(lambda: _raise_errno_on(errno.ENOSPC, other)))
    assert not isinstance(caught.value, SpinalError) and caught.value.filename == str(other)


@contextlib.contextmanager
def _file_size_limit(limit):
    """``ulimit -f`` of ``limit`` bytes on this process, SIGXFSZ ignored (Python ignores it
    from startup), so a write past it fails with EFBIG instead of killing the process."""
    soft, hard = resource.getrlimit(resource.RLIMIT_FSIZE)
    previous = signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (limit, hard))
    try:
        yield
    finally:
        resource.setrlimit(resource.RLIMIT_FSIZE, (soft, hard))
        signal.signal(signal.SIGXFSZ, previous)


def _library_writers():
    """The writers that drop the errno: numpy's tofile (through a file or a path) and
    torch.save to a path (its C++ file writer)."""
    import torch

    big = np.zeros(1 << 17)
    return {"np.save(file)": lambda out: fsutil.atomic_save(out, lambda f: np.save(f, big)),
            "np.save(path)": lambda out: atomic_file(out, lambda tmp: np.save(tmp, big)),
            "torch.save(file)": lambda out: fsutil.atomic_save(
                out, lambda f: torch.save({"w": torch.from_numpy(big)}, f)),
            "torch.save(path)": lambda out: atomic_file(
                out, lambda tmp: torch.save({"w": torch.from_numpy(big)}, tmp)),
            "directory": lambda out: atomic_directory(
                out.with_suffix(""), lambda d: np.save(d / "w.npy", big), owned=_owned)}


def _small_writers():
    """numpy's tofile of an array smaller than its stdio buffer: the failed flush at its
    fclose is ignored, and np.save returns having written part of the file."""
    small = np.zeros(512, dtype=np.float32)
    return {"small np.save(file)": lambda out: fsutil.atomic_save(out,
                                                                  lambda f: np.save(f, small)),
            "small np.save(path)": lambda out: atomic_file(out,
                                                           lambda tmp: np.save(tmp, small)),
            "small directory": lambda out: atomic_directory(
                out.with_suffix(""), lambda d: np.save(d / "w.npy", small), owned=_owned)}


def test_a_file_size_limit_is_file_too_large_whatever_the_writer_raised(tmp_path):
    writers = _library_writers()
    for name, write in {**writers, **_small_writers()}.items():
        out = tmp_path / "new" / "x.npy"
        with _file_size_limit(1024), pytest.raises(fsutil.NoRoomError) as caught:
            write(out)
        assert caught.value.code == errno.EFBIG, name
        assert str(caught.value).startswith(f"{caught.value.path}: File too large ("), name
        assert _names(tmp_path) == [], name
    # Under the limit the same writers write, and a failure there is not EFBIG.
    with _file_size_limit(64 << 20):
        writers["np.save(path)"](tmp_path / "x.npy")
        with pytest.raises(RuntimeError, match="a bug"):
            atomic_file(tmp_path / "y.npy", _half_then(lambda: _raise(RuntimeError("a bug"))))
    assert _names(tmp_path) == ["x.npy"]


def _raise(err):
    raise err


#: Run in a private mount namespace over a small tmpfs (test below): each library writer
#: fills it and must raise NoRoomError(ENOSPC), leaving the tmpfs as it was.
_FULL_DISK_DRIVER = """
import errno, json, os, sys
from pathlib import Path
sys.path.insert(0, {tests!r})
from test_fsutil import _library_writers
import numpy as np
from spinal_hw.fsutil import NoRoomError, atomic_save
full = {full!r}
results = {{}}
for name, write in _library_writers().items():
    try:
        write(Path(full, "new", "x.npy"))
        results[name] = "written"
    except NoRoomError as err:
        results[name] = [errno.errorcode[err.code], str(err), os.listdir(full)]
# One page left: np.save's header fits, its small array's stdio flush at fclose does not
# (and numpy ignores that failure).
st = os.statvfs(full)
with open(os.path.join(full, "filler"), "wb") as f:
    f.write(bytes((st.f_bavail - 1) * st.f_frsize))
small = np.zeros(1000, dtype=np.float32)
try:
    atomic_save(Path(full, "small.npy"), lambda f: np.save(f, small))
    results["small"] = "written"
except NoRoomError as err:
    os.remove(os.path.join(full, "filler"))
    results["small"] = [errno.errorcode[err.code], str(err), os.listdir(full)]
print(json.dumps(results))
"""


def test_a_full_file_system_is_no_space_left_whatever_the_writer_raised(tmp_path):
    """numpy's tofile raises 'N requested and M written' and torch.save to a path a
    RuntimeError of its zip writer, neither with an errno: the full tmpfs is found by its
    free space, and nothing is left on it."""
    full = tmp_path / "full"
    full.mkdir()
    driver = tmp_path / "driver.py"
    driver.write_text(_FULL_DISK_DRIVER.format(tests=str(Path(__file__).parent),
                                               full=str(full)))
    # 256 KiB: room for the folders and part of each 1 MiB output.
    script = f"mount -t tmpfs -o size=256k tmpfs {full} && exec {sys.executable} {driver}"
    done = subprocess.run(["unshare", "--map-root-user", "--mount", "sh", "-c", script],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    results = json.loads(done.stdout.splitlines()[-1])
    assert set(results) == {*_library_writers(), "small"}
    for name, (code, message, left) in results.items():
        assert code == "ENOSPC", (name, message)
        assert message.startswith(f"{full}/small.npy" if name == "small" else f"{full}/new/x"), \
            (name, message)
        assert ": No space left on device (" in message, (name, message)
        assert left == [], (name, left)


def test_a_cache_entry_that_does_not_fit_is_named_as_the_entry(tmp_path):
    """The writer in make names its scratch folder; the error names root/key, and neither
    the scratch folder nor the cache folders made for it stay."""
    root = tmp_path / "cache" / "gen"

    def make(d):
        atomic_directory(d, _half_then(_disk_full), owned=_owned)

    with pytest.raises(fsutil.NoRoomError) as caught:
        fsutil.cached_directory(root, "k", "info.json", make)
    assert str(caught.value).startswith(f"{root / 'k'}: No space left on device (")
    assert str(caught.value).endswith("move the cache, $SPINAL_HW_CACHE); the unfinished entry "
                                      "is removed")
    assert _names(tmp_path) == []
    # An errno-less failure in make while the disk has room propagates as it was.
    with pytest.raises(RuntimeError, match="a bug"):
        fsutil.cached_directory(root, "k", "info.json", lambda d: _raise(RuntimeError("a bug")))
    with pytest.raises(fsutil.NoRoomError, match=f"{root / 'k'}: No space"):
        fsutil.cached_directory(root, "k", "info.json", lambda d: _disk_full())
    assert _names(tmp_path) == []
