"""Atomic writes of the project's outputs: nothing a user types loses data.

Every command that writes a directory (``quantize``, ``generate``, ``record``, ``size``, the
synthesis cache) or a single file goes through :func:`atomic_directory` or
:func:`atomic_file`:

* The output is written to a hidden sibling ``.NAME.tmp-PID`` and renamed into place only
  once complete, so a failed or interrupted run leaves the previous output as it was.
* An existing output is replaced only when it is empty or is what the command writes (the
  caller's ``owned`` predicate); anything else is refused with one line unless the caller
  passes ``force``. A regular file is never replaced by a directory, nor a directory by a
  file, and neither is anything that is not a regular file (``-o /dev/null``), force or not;
  the working directory and the directories above it are never replaced, nor an output
  that is one of the command's inputs or holds one (the caller's ``inputs``).
* Nothing is written inside an artifact directory (one holding the manifest
  :data:`spinal_hw.paths.ARTIFACT_MANIFEST`), which lists every file it holds, so that any
  file added there would make every later load refuse it; nor is one replaced except by a
  command that writes artifacts (its ``owned`` recognises one), ``force`` or not.
* An output that does not fit (a full file system, a used-up quota, the process's file-size
  limit) is refused as one :class:`NoRoomError` naming it, whatever the writing library
  raised (:func:`_no_room`); the folders the write made for it are removed again.
* The hidden siblings a killed run (SIGKILL, power loss) left behind are removed by the next
  write to the same path, once no process of their PID runs (:func:`remove_stale`); a run
  killed between moving the previous output aside and renaming the new one in gets its
  previous output back.

Paths are resolved first (``-o .``, ``-o ..``, symbolic links): a link to an output is
followed, and the output it points to is replaced, so the link stays valid; a dangling link
whose target's folder does not exist is refused rather than that folder made.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import os
import re
import shutil
import tempfile
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import BinaryIO

from spinal_hw.cache import touch
from spinal_hw.errors import OutputError, SpinalError
from spinal_hw.paths import CACHE_ENV, is_artifact_dir

__all__ = ["NoRoomError", "atomic_directory", "atomic_file", "atomic_save", "check_inputs",
           "check_output_dir", "check_output_file", "check_writable", "no_room_at",
           "remove_stale",
           "resolve_output",
           "resolve_path", "sha256_file", "sibling_target", "tmp_sibling", "unprovable"]

#: What a refusal calls the expected content when the caller does not say.
DEFAULT_WHAT = "an output of this command"


def unprovable(path: Path) -> bool:
    """The ``owned`` predicate of a format that records nothing of what wrote it (``.npy``,
    a ``torch.save`` state_dict): no existing file is the command's own, so replacing one
    takes ``force``; the refusal says why rather than calling the file foreign."""
    return False


def _sibling(out: Path, kind: str, suffix: str = "") -> Path:
    return out.with_name(f".{out.name}.{kind}-{os.getpid()}{suffix}")


#: A hidden sibling's name: ``.NAME.tmp-PID`` or ``.NAME.old-PID``, then ``NAME``'s suffix.
_SIBLING_NAME = re.compile(r"\.(.+?)\.(?:tmp|old)-\d+.*")


def sibling_target(name: str) -> str | None:
    """The output name whose hidden sibling (:func:`atomic_directory`, :func:`atomic_file`)
    ``name`` is, or ``None`` for any other name."""
    match = _SIBLING_NAME.fullmatch(name)
    return match[1] if match else None


def _may_run(pid: int) -> bool:
    """Whether a process ``pid`` may exist (unsure counts as yes: its files are kept)."""
    if pid <= 0:
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError):
        # PermissionError: it runs under another user. OverflowError: no PID of ours.
        return True
    return True


def _remove(path: Path) -> bool:
    try:
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
        else:
            path.unlink()
    except OSError:
        return False
    return True


def _fsync_dir(path: Path) -> None:
    # The rename is durable only once its directory is flushed; best effort (some file
    # systems refuse to open a directory for fsync).
    with contextlib.suppress(OSError):
        fd = os.open(path, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def remove_stale(out: str | Path) -> list[Path]:
    """Remove the ``.NAME.tmp-PID`` and ``.NAME.old-PID`` siblings of ``out`` that runs no
    longer running left behind.

    A sibling whose PID may still run (this process included) is kept: it may be another
    run's output in the making. When ``out`` is missing and a stale ``.NAME.old-PID`` exists,
    a run was killed between moving its previous output aside and renaming the new one in:
    the newest such copy is renamed back to ``out`` instead of being removed.

    Parameters
    ----------
    out : str or Path
        The output path (file or directory) whose siblings to clean; not resolved here.

    Returns
    -------
    list of Path
        The siblings removed (not the one restored).
    """
    out = Path(out)
    pattern = re.compile(rf"\.{re.escape(out.name)}\.(tmp|old)-(\d+)(?:{re.escape(out.suffix)})?")
    try:
        entries = list(out.parent.iterdir())
    except OSError:
        return []
    stale: dict[str, list[Path]] = {"tmp": [], "old": []}
    for entry in entries:
        match = pattern.fullmatch(entry.name)
        if match and not _may_run(int(match[2])):
            stale[match[1]].append(entry)
    if stale["old"] and not out.exists() and not out.is_symlink():
        newest = max(stale["old"], key=lambda p: p.lstat().st_mtime)
        # Never removed, even when the rename fails: it may be the only copy.
        stale["old"].remove(newest)
        with contextlib.suppress(OSError):
            newest.rename(out)
    return [p for p in stale["tmp"] + stale["old"] if _remove(p)]


def resolve_path(path: str | Path) -> Path | None:
    """``path`` absolute and link-free, or ``None`` where it cannot be resolved: a symbolic
    link loop (``Path.resolve`` raises ``RuntimeError`` for one up to Python 3.12, an
    ``OSError`` after)."""
    try:
        return Path(path).resolve()
    except (RuntimeError, OSError):
        return None


def resolve_output(out: str | Path) -> Path:
    """The absolute, link-free path an output ``out`` is written to.

    Raises
    ------
    OutputError
        ``out`` cannot be resolved (a symbolic link loop), or is a dangling link whose
        target's folder does not exist (a writer would create it).
    """
    path = resolve_path(out)
    if path is None:
        raise OutputError(f"{out}: cannot resolve the path (a symbolic link loop); give "
                          "another output path")
    # A dangling link says where the output goes, not that folders may be made there: the
    # writers' mkdir(parents=True) would create the target's missing folders (/nonexistent).
    if os.path.islink(out) and not path.exists() and not path.parent.is_dir():
        raise OutputError(f"{out}: is a symbolic link to {path}, whose folder does not exist; "
                          "refusing to create it (give another output path or fix the link)")
    return path


def tmp_sibling(path: Path) -> Path:
    """The hidden sibling ``.NAME.tmp-PID`` + ``path``'s suffix that :func:`atomic_file`
    writes ``path`` through (the suffix keeps the format a writer may infer from it), for
    a writer that renames into place itself; :func:`remove_stale` knows its name."""
    return _sibling(path, "tmp", path.suffix)


def _resolved(out: str | Path) -> tuple[Path, str]:
    """The absolute, link-free path of ``out`` and the name errors give it."""
    path = resolve_output(out)
    # The resolved path only where the name alone does not say it (".", "..", a link).
    name = str(out) if Path(os.path.abspath(out)) == path else f"{out} ({path})"
    return path, name


def _owns(owned: Callable[[Path], bool], path: Path) -> bool:
    try:
        return bool(owned(path))
    except OSError:
        return False


def _empty_dir(path: Path) -> bool:
    try:
        return path.is_dir() and not any(path.iterdir())
    except OSError:
        return False


#: Paths a command reads, which its output must neither be nor hold (``None`` entries, an
#: option not given, are skipped).
Inputs = Iterable["str | Path | None"]


def _check_inputs(path: Path, name: str, inputs: Inputs,
                  owned: Callable[[Path], bool] | None = None) -> None:
    """Refuse an output ``path`` that is one of ``inputs`` or a directory above one: the
    write would delete what the command reads (``quantize out/ckpt.pt -o out``), and
    ``force`` does not change that. So is an existing ``path`` inside an input directory
    (``train -o dataset/meta --force``: replacing it would delete part of that input),
    unless ``owned`` says it is this command's own output (a training run kept there)."""
    for given in inputs:
        if given is None:
            continue
        source = resolve_path(given)
        # An input that cannot be resolved is its reader's to report.
        if source is None:
            continue
        if source == path or path in source.parents:
            raise OutputError(f"{name}: is or holds the input {given}; refusing to replace "
                              "it, --force or not (give another output path)")
        # A new path there, or an empty directory, adds to the input and replaces none of
        # it.
        if (source in path.parents and path.exists() and not _empty_dir(path)
                and not (owned is not None and _owns(owned, path))):
            raise OutputError(f"{name}: exists inside the input directory {given} and is "
                              "not an output of this command; refusing to replace part of "
                              "the input, --force or not (give a path outside it)")


def _check_artifact(path: Path, name: str, owned: Callable[[Path], bool] | None) -> None:
    """Refuse an output ``path`` inside an artifact directory (:func:`is_artifact_dir`),
    or that is one and not ``owned``: its manifest lists every file, so a file written
    there would make every later load refuse the artifact, ``force`` or not. Only the
    existing folders above ``path`` are looked at, a manifest read only where there is one
    (a stat per folder)."""
    for above in path.parents:
        if is_artifact_dir(above):
            raise OutputError(f"{name}: is inside the artifact directory {above}, whose "
                              "manifest lists every file: a file written there would make "
                              "the artifact unusable; refusing, --force or not (give a path "
                              "outside it)")
    if path.is_dir() and is_artifact_dir(path) and not (owned is not None
                                                         and _owns(owned, path)):
        raise OutputError(f"{name}: is the artifact directory {path}, whose manifest lists "
                          "every file: the outputs of this command written there would make "
                          "the artifact unusable; refusing, --force or not (give another "
                          "output path)")


def _check_dir(path: Path, name: str, owned: Callable[[Path], bool], force: bool,
               what: str) -> None:
    with contextlib.suppress(OSError):
        cwd = Path.cwd().resolve()
        if path == cwd or path in cwd.parents:
            raise OutputError(f"{name}: is the working directory or contains it; refusing to "
                              "replace it (give another output directory)")
    if not path.exists():
        return
    if not path.is_dir():
        raise OutputError(f"{name}: exists and is not a directory; a file is never replaced "
                          "by a directory (remove it or give another path)")
    try:
        empty = not any(path.iterdir())
    except OSError as err:
        raise OutputError(f"{name}: cannot list it ({err.strerror}); refusing to replace "
                          "it") from None
    if empty or force or _owns(owned, path):
        return
    raise OutputError(f"{name}: exists and is not {what}; refusing to replace it (pass "
                      "--force to replace it)")


def _check_file_name(out: str | Path) -> None:
    # Path("d/") is Path("d"): the slash the user typed, which says a directory, is lost.
    text = str(out) if isinstance(out, str) else ""
    if text.endswith(("/", "/.", "/..")) or text in (".", ".."):
        raise OutputError(f"{out}: names a directory (ends in '/' or '.'); give a file path")


def _check_file(path: Path, name: str, owned: Callable[[Path], bool] | None, force: bool,
                what: str) -> None:
    if path.is_dir():
        raise OutputError(f"{name}: is a directory; a directory is never replaced by a file "
                          "(give a file path)")
    if not path.exists():
        return
    if not path.is_file():
        raise OutputError(f"{name}: exists and is not a regular file; refusing to replace it "
                          "(give a file path)")
    if owned is unprovable and not force:
        raise OutputError(f"{name}: exists, and {what} records nothing of what wrote it; "
                          "refusing to replace it (pass --force to replace it)")
    if owned is not None and not force and not _owns(owned, path):
        raise OutputError(f"{name}: exists and is not {what}; refusing to replace it (pass "
                          "--force to replace it)")


class NoRoomError(OutputError):
    """An output that did not fit where it goes: its file system is full, the user's quota
    there is used up, or a file reached the process's file-size limit (``ulimit -f``).

    Attributes
    ----------
    path : Path
        The output (or cache entry), resolved.
    code : int
        ``errno.ENOSPC``, ``errno.EDQUOT`` or ``errno.EFBIG``.

    With ``cache`` (what moves the cache: ``"$SPINAL_HW_CACHE"``, an option) the path is a
    cache entry, and the advice names that rather than another output path.
    """

    def __init__(self, path: Path, code: int, name: str | None = None, *,
                 cache: str | None = None):
        self.path, self.code = path, code
        advice = _NO_ROOM[code]
        if cache and code != errno.EFBIG:
            # A cache entry: the user named no path there; the cache's folder is what moves.
            advice = f"{advice.split(':')[0]}: free space there or move the cache, {cache}"
        tail = "the unfinished entry is removed" if cache else "the output is left as it was"
        super().__init__(f"{name or path}: {os.strerror(code)} ({advice}); {tail}")


#: The operating system's refusals that say the output does not fit, and what to do.
_NO_ROOM = {
    errno.ENOSPC: "the file system holding it is full: free space there or give another "
                  "output path",
    errno.EDQUOT: "the disk quota there is used up: free space or give another output path",
    errno.EFBIG: "a file reached this process's file-size limit (ulimit -f): raise it or "
                 "write less",
}

#: Fewer free blocks than this after a failed write mean the file system is full: the
#: kernel writes what fits before it refuses the rest, so a write that failed for want of
#: space leaves (next to) none.
_FULL_BLOCKS = 16


def _errno_of(err: BaseException) -> int | None:
    """The ``errno`` of the first operating-system error in ``err``'s chain of causes: a
    library may wrap the ``OSError`` its write raised (``torch.save`` into a file object
    raises a ``RuntimeError`` whose context is the ``OSError``)."""
    seen: list[BaseException] = []
    while err is not None and not any(err is s for s in seen):
        if isinstance(err, OSError) and err.errno is not None:
            return err.errno
        seen.append(err)
        err = err.__cause__ or err.__context__
    return None


def _files(where: Path) -> Iterable[Path]:
    if where.is_file():
        yield where
    elif where.is_dir():
        for folder, _, names in os.walk(where):
            for name in names:
                yield Path(folder, name)


def _at_size_limit(where: Path) -> bool:
    """Whether a file of ``where`` (a file, or the files under a folder) has reached the
    process's file-size limit (``RLIMIT_FSIZE``): a write stops exactly there."""
    try:
        import resource
    except ImportError:  # not a Unix
        return False
    limit = resource.getrlimit(resource.RLIMIT_FSIZE)[0]
    if limit == resource.RLIM_INFINITY:
        return False
    for f in _files(where):
        with contextlib.suppress(OSError):
            if f.stat().st_size >= limit:
                return True
    return False


def _full(where: Path) -> bool:
    """Whether the file system holding ``where`` is out of space or of inodes."""
    folder = where if where.is_dir() else where.parent
    try:
        st = os.statvfs(folder)
    except OSError:
        return False
    return st.f_bavail < _FULL_BLOCKS or (st.f_files > 0 and st.f_favail == 0)


def _no_room(err: BaseException, where: Path) -> int | None:
    """``errno.ENOSPC``, ``EDQUOT`` or ``EFBIG`` where ``err``, raised while writing
    ``where`` (the hidden sibling, before it is removed), says the output did not fit;
    else ``None``.

    The operating system's ``errno`` decides where ``err`` or its causes carry one. Some
    writers drop it: numpy's ``tofile`` (under ``np.save`` into a file) raises
    ``OSError('N requested and M written')``, and ``torch.save`` to a path a
    ``RuntimeError`` of its zip writer. Then the file system is asked instead: a file of
    ``where`` at the file-size limit, or no space left where it lies. A failure while
    there is room stays what it was (a bug remains a bug).
    """
    code = _errno_of(err)
    if code is not None:
        return code if code in _NO_ROOM else None
    return no_room_at(where)


def no_room_at(where: Path) -> int | None:
    """``errno.EFBIG`` when a file of ``where`` (a file, or the files under a folder) has
    reached the process's file-size limit, ``errno.ENOSPC`` when the file system holding
    it is out of space or inodes, else ``None``: for a failure whose own report lost the
    cause (a tool's build that stopped with a bare exit status)."""
    if _at_size_limit(where):
        return errno.EFBIG
    if _full(where):
        return errno.ENOSPC
    return None


def _ours(err: OSError, path: Path, own: tuple[Path, ...]) -> bool | None:
    """Whether ``err`` names ``path``, its hidden siblings ``own`` or a folder above it
    (``None``: it names no file)."""
    if not isinstance(err.filename, str):
        return None
    where = Path(err.filename)
    return (where == path or where in path.parents
            or (where.parent == path.parent and where.name.startswith(f".{path.name}."))
            or any(where == o or o in where.parents for o in own))


@contextlib.contextmanager
def _writing(path: Path, name: str, *own: Path):
    """Report an operating-system error on ``path`` (called ``name``), its hidden siblings
    ``own`` or the folders above it as one error naming ``name``: the user typed that
    path, not the sibling's name. Errors on other files (an input ``fill`` reads) pass
    unchanged. An output that did not fit (:func:`_no_room` of ``own[0]``, what is being
    written) is a :class:`NoRoomError`, whatever raised it, unless it names another file."""
    try:
        yield
    except SpinalError:
        raise
    except Exception as err:
        ours = _ours(err, path, own) if isinstance(err, OSError) else None
        if ours is False:
            raise
        code = _no_room(err, own[0] if own else path)
        if code is not None:
            raise NoRoomError(path, code, name) from None
        if ours:
            raise OutputError(f"{name}: cannot write here ({err.strerror or err})") from None
        raise


def _make_folders(folder: Path) -> list[Path]:
    """``folder`` and the folders above it made where missing (``mkdir -p``); those it
    made, deepest first, for :func:`_unmake_folders`."""
    made = []
    missing = folder
    while not missing.exists() and missing.parent != missing:
        made.append(missing)
        missing = missing.parent
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except BaseException:
        _unmake_folders(made)
        raise
    return made


def _unmake_folders(made: list[Path]) -> None:
    """Remove the folders :func:`_make_folders` made, where still empty: a write that
    failed leaves no trace (another writer's files keep theirs)."""
    for folder in made:
        with contextlib.suppress(OSError):
            folder.rmdir()


def sha256_file(path: str | Path) -> str:
    """The SHA-256 of a file's bytes (hex), read in 1 MiB chunks: what manifests record."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            digest.update(chunk)
    return digest.hexdigest()


def check_inputs(out: str | Path, inputs: Inputs,
                 owned: Callable[[Path], bool] | None = None) -> Path:
    """Refuse an output ``out`` that is one of ``inputs`` or holds one, or exists inside an
    input directory and is not ``owned``, whatever else may be replaced there (for a
    writer that checks the rest itself).

    Returns
    -------
    Path
        ``out`` resolved.

    Raises
    ------
    OutputError
        ``out`` is, or is a directory above, one of ``inputs`` (``None`` entries skipped),
        or exists inside one that is a directory and is not ``owned`` (without ``owned``:
        exists there).
    """
    path, name = _resolved(out)
    _check_inputs(path, name, inputs, owned)
    return path


def check_writable(out: str | Path, name: str | None = None) -> Path:
    """Refuse, before the work, a file output ``out`` whose folder does not exist or where
    the operating system refuses a new file (a read-only file system, ``/proc``): for a
    writer that neither makes the folders nor names ``out`` when it fails (a simulator
    writing a waveform). A file is made and removed there under ``out``'s hidden sibling
    name (:func:`tmp_sibling`), which :func:`remove_stale` knows, so nothing is left.

    Parameters
    ----------
    out : str or Path
        The file to write.
    name : str, optional
        What the refusal calls it (default ``out``): the option that gave it.

    Returns
    -------
    Path
        ``out`` resolved.

    Raises
    ------
    OutputError
        ``out`` cannot be resolved, lies inside an artifact directory, or its folder is
        missing or refuses a new file.
    """
    path = resolve_output(out)
    _check_artifact(path, name or str(out), None)
    err = _probe(tmp_sibling(path))
    if err is not None:
        raise OutputError(f"{name or out}: cannot write a file in {path.parent} "
                          f"({err.strerror or err}; the folder must exist and be "
                          f"writable)")
    return path


def _probe(probe: Path) -> OSError | None:
    """Make and remove the file ``probe`` (a hidden sibling name, which :func:`remove_stale`
    knows): ``None`` when the folder takes it, else the operating system's refusal."""
    try:
        with open(probe, "xb"):
            pass
    except FileExistsError:
        return None    # this process's own sibling (an earlier write): the folder takes files
    except OSError as err:
        return err
    with contextlib.suppress(OSError):
        probe.unlink()
    return None


def _check_creatable(path: Path, name: str) -> None:
    """Refuse, before the work, an output ``path`` where no file can be made: the nearest
    existing folder above it (where a writer would make it, or the folders it lacks) is a
    file, or refuses a new file (``/proc``, ``/sys``, a read-only file system). A file is
    made and removed there under the hidden sibling name of what would go there
    (:func:`tmp_sibling`, which :func:`remove_stale` knows): one create and one unlink."""
    first = path
    while not first.parent.exists() and first.parent != first:
        first = first.parent
    folder = first.parent
    if not folder.is_dir():
        raise OutputError(f"{name}: cannot write here ({folder} is not a folder)")
    err = _probe(tmp_sibling(first))
    if err is not None:
        raise OutputError(f"{name}: cannot write here (no file can be made in {folder}: "
                          f"{err.strerror or err})")


def check_output_dir(out: str | Path, *, owned: Callable[[Path], bool], force: bool = False,
                     what: str = DEFAULT_WHAT, inputs: Inputs = ()) -> Path:
    """Refuse now what :func:`atomic_directory` would refuse, before any expensive work.

    Parameters
    ----------
    out, owned, force, what, inputs
        As for :func:`atomic_directory`.

    Returns
    -------
    Path
        ``out`` resolved.

    Raises
    ------
    OutputError
        See :func:`atomic_directory`; also where the nearest existing folder above ``out``
        is a file or refuses a new file (a probe file made and removed there).
    """
    path, name = _resolved(out)
    _check_inputs(path, name, inputs, owned)
    _check_artifact(path, name, owned)
    _check_dir(path, name, owned, force, what)
    _check_creatable(path, name)
    return path


def check_output_file(out: str | Path, *, owned: Callable[[Path], bool] | None = None,
                      force: bool = False, what: str = DEFAULT_WHAT,
                      inputs: Inputs = ()) -> Path:
    """Refuse now what :func:`atomic_file` would refuse, before any expensive work.

    Parameters
    ----------
    out, owned, force, what, inputs
        As for :func:`atomic_file`.

    Returns
    -------
    Path
        ``out`` resolved.

    Raises
    ------
    OutputError
        See :func:`atomic_file`; also where the nearest existing folder above ``out`` is a
        file or refuses a new file (a probe file made and removed there).
    """
    _check_file_name(out)
    path, name = _resolved(out)
    _check_inputs(path, name, inputs, owned)
    _check_artifact(path, name, owned)
    _check_file(path, name, owned, force, what)
    _check_creatable(path, name)
    return path


def atomic_directory(out: str | Path, fill: Callable[[Path], None], *,
                     owned: Callable[[Path], bool], force: bool = False,
                     what: str = DEFAULT_WHAT, inputs: Inputs = ()) -> Path:
    """Create directory ``out`` by letting ``fill`` populate a hidden sibling, then renaming
    it into place.

    Parameters
    ----------
    out : str or Path
        The directory to write. Missing parents are created.
    fill : callable
        ``fill(tmp)`` writes the content into the empty directory ``tmp``.
    owned : callable
        ``owned(path)`` says whether an existing directory is what this command writes (an
        artifact's ``manifest.json``, a dataset's ``meta/info.json``); such a directory, or
        an empty one, is replaced.
    force : bool
        Replace an existing directory even when it is not ``owned``. A file, the working
        directory and its parents are refused all the same.
    what : str
        What ``owned`` recognises, for the refusal (``"an artifact directory"``).
    inputs : iterable of str, Path or None
        The paths the command reads (``None``: not given); ``out`` must not be one of them
        nor a directory above one, nor exist inside one and not be ``owned``, ``force`` or
        not.

    Returns
    -------
    Path
        ``out`` resolved.

    Raises
    ------
    OutputError
        Before ``fill`` runs, and again before the rename (something may have appeared
        meanwhile): ``out`` is a file or anything but a directory, the working directory or
        one above it, one of ``inputs`` or above one, inside an artifact directory or one
        that is not ``owned`` (``force`` or not), or a non-empty directory that is not
        ``owned`` (without ``force``);
        or the operating system refuses to write there (named as ``out``).
        Whatever ``fill`` raises propagates; on any error the hidden sibling is removed and
        ``out`` is left as it was.
    """
    path, name = _resolved(out)
    _check_inputs(path, name, inputs, owned)
    _check_artifact(path, name, owned)
    remove_stale(path)
    _check_dir(path, name, owned, force, what)
    tmp, old = _sibling(path, "tmp"), _sibling(path, "old")
    made: list[Path] = []
    try:
        with _writing(path, name, tmp, old):
            made = _make_folders(path.parent)
            # Ours from an earlier call of this process that died half-way (remove_stale
            # keeps it).
            shutil.rmtree(tmp, ignore_errors=True)
            tmp.mkdir()
            fill(tmp)
            _check_size_limit(tmp)
            _check_artifact(path, name, owned)
            _check_dir(path, name, owned, force, what)
            if path.exists():
                path.rename(old)
            tmp.rename(path)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        if old.exists() and not path.exists():
            old.rename(path)
        _unmake_folders(made)
        raise
    _fsync_dir(path.parent)
    shutil.rmtree(old, ignore_errors=True)
    return path


def atomic_save(out: str | Path, save: Callable[[BinaryIO], None], *,
                owned: Callable[[Path], bool] | None = None, force: bool = False,
                what: str = DEFAULT_WHAT, inputs: Inputs = ()) -> Path:
    """:func:`atomic_file` for writers of an open binary file (``np.save``, ``np.savez``,
    ``torch.save``): ``save(f)`` writes the whole content to ``f``.

    Given a name instead, ``np.save`` and ``np.savez`` append their suffix to an output
    named without it and write another file, and ``torch.save`` reports an unwritable path
    as a ``RuntimeError``; through a file object the sibling is the file written and an
    unwritable path is the ``OSError`` :func:`atomic_file` names. The parameters and errors
    are :func:`atomic_file`'s.
    """

    def write(tmp: Path) -> None:
        with open(tmp, "wb") as f:
            save(f)
            f.flush()
            # numpy's tofile writes a small array through a C stdio buffer whose failed
            # flush at fclose it ignores (a full disk, the file-size limit): the file ends
            # before the position numpy set, and no error was raised.
            end = os.fstat(f.fileno()).st_size
            if f.tell() > end:
                raise _LostBytes(f"{f.tell() - end} bytes the writer of {out} wrote were "
                                 "not written")

    return atomic_file(out, write, owned=owned, force=force, what=what, inputs=inputs)


class _LostBytes(RuntimeError):
    """A writer returned, but its file is shorter than what it wrote (:func:`atomic_save`);
    :func:`_no_room` says why."""


def _check_size_limit(tmp: Path) -> None:
    """Refuse what a writer wrote when a file of it (``tmp``, or a file under it) stops at
    the file-size limit: a writer that ignores a failed write (numpy's tofile of a small
    array through a path) returns having written part of it."""
    if _at_size_limit(tmp):
        raise OSError(errno.EFBIG, os.strerror(errno.EFBIG))


def _write_synced(tmp: Path, write: Callable[[Path], None], path: Path) -> None:
    write(tmp)
    if not tmp.is_file():
        raise RuntimeError(f"the writer of {path} did not write {tmp}")
    _check_size_limit(tmp)
    fd = os.open(tmp, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def atomic_file(out: str | Path, write: Callable[[Path], None], *,
                owned: Callable[[Path], bool] | None = None, force: bool = False,
                what: str = DEFAULT_WHAT, inputs: Inputs = ()) -> Path:
    """Create file ``out`` by letting ``write`` write a hidden sibling, then renaming it.

    The sibling is ``.NAME.tmp-PID`` followed by ``out``'s suffix (``.x.npy.tmp-7.npy``), so
    writers that append their suffix to a name without it (``np.save``, ``np.savez``) write
    the file they are given. It is flushed to disk before the rename.

    Parameters
    ----------
    out : str or Path
        The file to write. Missing parents are created.
    write : callable
        ``write(tmp)`` writes the whole content to the path ``tmp``.
    owned : callable, optional
        ``owned(path)`` says whether an existing file is what this command writes; without
        it any existing regular file is replaced; :func:`unprovable` for a format that
        cannot say (every existing file then takes ``force``).
    force : bool
        Replace an existing file even when it is not ``owned``. A directory or anything but
        a regular file is refused all the same.
    what : str
        What ``owned`` recognises, for the refusal.
    inputs : iterable of str, Path or None
        The paths the command reads (``None``: not given); ``out`` must not be one of them,
        nor exist inside one and not be ``owned``, ``force`` or not.

    Returns
    -------
    Path
        ``out`` resolved.

    Raises
    ------
    OutputError
        ``out`` is a directory or not a regular file, is one of ``inputs``, lies inside an
        artifact directory (``force`` or not), or exists and is not ``owned`` (without
        ``force``); checked before ``write`` runs and again before the rename.
        Also when the operating system refuses to write ``out``, its sibling or a folder
        above it (a read-only file system, ``/proc``), naming ``out``.
    RuntimeError
        ``write`` returned without writing ``tmp`` (a bug of the caller).
    """
    _check_file_name(out)
    path, name = _resolved(out)
    _check_inputs(path, name, inputs, owned)
    _check_artifact(path, name, owned)
    remove_stale(path)
    _check_file(path, name, owned, force, what)
    tmp = tmp_sibling(path)
    made: list[Path] = []
    done = False
    try:
        with _writing(path, name, tmp):
            made = _make_folders(path.parent)
            _write_synced(tmp, write, path)
            _check_artifact(path, name, owned)
            _check_file(path, name, owned, force, what)
            os.replace(tmp, path)
        done = True
    finally:
        if tmp.is_dir() and not tmp.is_symlink():
            shutil.rmtree(tmp, ignore_errors=True)
        else:
            tmp.unlink(missing_ok=True)
        if not done:
            _unmake_folders(made)
    _fsync_dir(path.parent)
    return path


#: What moves every cache of the tool, for a cache entry that did not fit.
_MOVE_CACHES = f"${CACHE_ENV}"


def cached_directory(root: str | Path, key: str, marker: str,
                     make: Callable[[Path], None]) -> Path:
    """The cache entry ``root/key``, made on a miss by ``make(tmp)`` writing into ``tmp``
    (a folder that does not exist yet, in a scratch folder of ``root``) and renamed into place.

    The entry is complete once ``root/key/marker`` exists; an entry without it is not served.
    When another process makes the same entry at the same time, the first rename wins and the
    others keep its entry (entries are keyed by content, so both are the same).

    Raises
    ------
    NoRoomError
        The entry did not fit (a full disk, a quota, the file-size limit), named as
        ``root/key`` rather than the scratch folder the writer was given, with the advice to
        move the caches (``$SPINAL_HW_CACHE``) rather than to give another output path.
    Whatever ``make`` raises; its scratch folder is removed and no entry is left, nor the
    folders above it that were made for it.
    """
    root = Path(root)
    out = root / key
    if (out / marker).is_file():
        touch(out)
        return out
    made: list[Path] = []
    scratch: Path | None = None
    done = False
    try:
        made = _make_folders(root)
        scratch = Path(tempfile.mkdtemp(prefix=".entry-", dir=root))
        make(scratch / "d")
        try:
            (scratch / "d").rename(out)
        except OSError:
            if not (out / marker).is_file():
                raise
        done = True
    except NoRoomError as err:
        # A writer in make named its scratch folder, which the user never typed.
        inside = scratch is not None and (err.path == scratch.resolve()
                                          or scratch.resolve() in err.path.parents)
        if not inside:
            raise
        raise NoRoomError(out, err.code, cache=_MOVE_CACHES) from None
    except SpinalError:
        raise
    except Exception as err:
        code = _no_room(err, scratch or root)
        if code is None:
            raise
        raise NoRoomError(out, code, cache=_MOVE_CACHES) from None
    finally:
        if scratch is not None:
            shutil.rmtree(scratch, ignore_errors=True)
        if not done:
            _unmake_folders(made)
    return out
