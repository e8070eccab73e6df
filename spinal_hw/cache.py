"""The tool's caches as their user sees them: what each holds, how much room it takes, and
removing entries by age, by a size budget or all of them (``spinal-hw cache``).

Every cache of :data:`spinal_hw.paths.CACHES` is a folder of entries, each a file or folder
keyed by content, so any entry may go: the next command that needs it makes it again (a
synthesis in minutes, a Verilator build in tens of seconds). An entry's last use is the
modification time of the entry itself, which the caches set when they serve it
(:func:`touch`), so "least recently used" means used, not made.

Only what a cache makes is an entry: a name of the cache's own pattern
(:attr:`spinal_hw.paths.Cache.entry`). Anything else in its folder is counted as foreign and
never removed, so a cache variable pointed at a folder of the user's own loses nothing of it.
Removing an entry never leaves half of it to be served: it is renamed out of its cache first
(:data:`REMOVING` and the entry's name), then deleted. A simulator build whose lock
(``.<entry>.lock`` beside it) another process holds is being built or reused right now, and
is left alone; the other caches have no locks, so clean them while no other spinal-hw command
runs. Hidden names are the caches' own bookkeeping (locks, a writer's scratch folder) and are
not entries, except a writer's scratch folder or half-removed entry (:data:`SCRATCH`) older
than :data:`STALE_SCRATCH_S`, which a killed process left behind.

This module is the foundation: it imports only :mod:`spinal_hw.paths` and
:mod:`spinal_hw.errors`.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import os
import re
import shutil
import stat
import time
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .errors import InputError
from .paths import CACHE_ENV, CACHES, cache_dir, cache_spec

__all__ = ["REMOVING", "SCRATCH", "STALE_SCRATCH_S", "Entry", "clean", "disk_bytes", "entries",
           "select", "summary", "touch"]

#: The prefix of an entry renamed out of its cache on its way to deletion.
REMOVING = ".removing-"
#: Hidden folders that writers make in a cache and remove themselves, unless killed:
#: :func:`spinal_hw.fsutil.cached_directory`'s, and a synthesis's work and Verilog folders
#: (:mod:`spinal_hw.estimate`).
SCRATCH = (REMOVING, ".entry-", ".work-", ".rtl-")
#: A writer's scratch folder this old was left by a killed process (a synthesis takes minutes).
STALE_SCRATCH_S = 24 * 3600.0


@dataclass(frozen=True)
class Entry:
    """One entry of a cache.

    Attributes
    ----------
    cache : str
        The cache's name (:data:`spinal_hw.paths.CACHES`).
    path : Path
    bytes : int
        Room on disk (allocated blocks, as ``du`` counts them).
    last_used : float
        Seconds since the epoch: when it was made or last served.
    """

    cache: str
    path: Path
    bytes: int
    last_used: float


def touch(entry: str | Path) -> None:
    """Mark ``entry`` used now, so that a size budget keeps it over older ones. A cache on a
    read-only file system still serves: the mark is then skipped."""
    with contextlib.suppress(OSError):
        os.utime(entry)


def disk_bytes(path: str | Path) -> int:
    """The room ``path`` takes on disk, everything under it included; links are not
    followed, and a file removed meanwhile counts nothing."""
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return 0
    total = st.st_blocks * 512
    if stat.S_ISDIR(st.st_mode):
        with contextlib.suppress(FileNotFoundError, NotADirectoryError):
            for child in os.scandir(path):
                total += disk_bytes(child.path)
    return total


def _kind(path: Path, pattern: str, now: float) -> str | None:
    """``"entry"``, ``"foreign"`` (not the cache's) or ``None`` (its bookkeeping)."""
    name = path.name
    if name.startswith("."):
        if not name.startswith(SCRATCH):
            return None
        try:
            return "entry" if now - path.lstat().st_mtime > STALE_SCRATCH_S else None
        except FileNotFoundError:
            return None
    return "entry" if re.fullmatch(pattern, name) else "foreign"


def _children(root: Path, pattern: str, groups: Sequence[tuple[str, str]], now: float
              ) -> Iterator[tuple[str, Path]]:
    try:
        children = sorted(root.iterdir())
    except (FileNotFoundError, NotADirectoryError):
        return
    group_patterns = dict(groups)
    for child in children:
        if child.name in group_patterns and child.is_dir() and not child.is_symlink():
            yield from _children(child, group_patterns[child.name], (), now)
            continue
        kind = _kind(child, pattern, now)
        if kind is not None:
            yield kind, child


def _names(names: Iterable[str] | None) -> list[str]:
    names = list(CACHES) if names is None else list(names)
    for name in names:
        cache_spec(name)  # an unknown name is refused in the registry's words
    return names


def entries(names: Iterable[str] | None = None, now: float | None = None) -> list[Entry]:
    """The entries of the caches ``names`` (default: all), in cache then name order."""
    return _scan(names, now)[0]


def _scan(names: Iterable[str] | None, now: float | None
          ) -> tuple[list[Entry], list[tuple[str, Path]]]:
    """The entries of the caches ``names``, and the foreign paths beside them (with the name
    of the cache they are in)."""
    now = time.time() if now is None else now
    found, foreign = [], []
    for name in _names(names):
        spec = CACHES[name]
        root = cache_dir(name)
        moved_by = spec.moved() or CACHE_ENV
        for folder in (root, root.parent):
            if folder.exists() and not folder.is_dir():
                raise InputError(f"{folder}: the {name} cache's folder is a file, not a folder "
                                 f"(${moved_by} names where the caches are)")
        for kind, path in _children(root, spec.entry, spec.groups, now):
            if kind == "foreign":
                foreign.append((name, path))
                continue
            try:
                used = path.lstat().st_mtime
            except FileNotFoundError:
                continue
            found.append(Entry(name, path, disk_bytes(path), used))
    return found, foreign


def summary(names: Iterable[str] | None = None, now: float | None = None) -> dict[str, Any]:
    """Each cache's location, what it holds, its entries and room, as a JSON-ready dict:
    ``root`` (the caches' root) and ``caches`` (one dict per cache: ``name``, ``path``,
    ``holds``, ``env`` when its own variable moved it, ``entries``, ``bytes``,
    ``oldest_use``/``newest_use`` in seconds since the epoch, ``None`` when empty, and
    ``foreign``: how many names there are not the cache's, which it never removes)."""
    names = _names(names)
    all_entries, foreign = _scan(names, now)
    caches = []
    for name in names:
        mine = [e for e in all_entries if e.cache == name]
        spec = CACHES[name]
        used = [e.last_used for e in mine]
        caches.append({
            "name": name, "path": str(cache_dir(name)), "holds": spec.holds,
            "env": spec.moved(),
            "entries": len(mine), "bytes": sum(e.bytes for e in mine),
            "oldest_use": min(used, default=None), "newest_use": max(used, default=None),
            "foreign": sum(1 for cache, _ in foreign if cache == name)})
    return {"root": str(cache_dir()), "caches": caches,
            "bytes": sum(c["bytes"] for c in caches)}


def select(found: Sequence[Entry], *, older_than_s: float | None = None,
           max_bytes: int | None = None, everything: bool = False,
           now: float | None = None) -> list[Entry]:
    """The entries of ``found`` to remove: all of them with ``everything``; else those unused
    for more than ``older_than_s``, and then the least recently used until the rest fit in
    ``max_bytes``."""
    if everything:
        return list(found)
    now = time.time() if now is None else now
    gone = [e for e in found if older_than_s is not None and now - e.last_used > older_than_s]
    if max_bytes is not None:
        old = {e.path for e in gone}
        kept = 0
        for e in sorted((e for e in found if e.path not in old), key=lambda e: -e.last_used):
            kept += e.bytes
            if kept > max_bytes:
                gone.append(e)
    return gone


@contextlib.contextmanager
def _unless_locked(entry: Path) -> Iterator[bool]:
    """Whether ``entry`` is free to remove, holding its lock (if it has one) meanwhile."""
    lock = entry.parent / f".{entry.name}.lock"
    try:
        fh = open(lock, "r+")
    except FileNotFoundError:
        yield True
        return
    with fh:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            if exc.errno not in (errno.EAGAIN, errno.EACCES):
                raise
            yield False
            return
        try:
            yield True
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def _remove(entry: Path) -> bool:
    """Remove ``entry``; ``False`` when its lock is held (it is in use) or it is gone."""
    with _unless_locked(entry) as free:
        if not free:
            return False
        if entry.name.startswith(REMOVING):
            doomed = entry
        else:
            doomed = entry.parent / f"{REMOVING}{entry.name}-{os.getpid()}"
            try:
                entry.rename(doomed)
            except FileNotFoundError:
                return False
    if doomed.is_dir() and not doomed.is_symlink():
        shutil.rmtree(doomed)
    else:
        doomed.unlink()
    return True


def clean(names: Iterable[str] | None = None, *, older_than_s: float | None = None,
          max_bytes: int | None = None, everything: bool = False, dry_run: bool = False,
          now: float | None = None) -> dict[str, Any]:
    """Remove the entries :func:`select` picks from the caches ``names`` (default: all).

    Returns
    -------
    dict
        ``removed`` (the paths, or those that would go under ``dry_run``), ``freed_bytes``,
        ``in_use`` (paths whose lock another process held, kept), ``left_entries`` and
        ``left_bytes`` (what the caches hold afterwards).

    Raises
    ------
    ValueError
        No way to pick was given, or a cache name is unknown.
    """
    if not everything and older_than_s is None and max_bytes is None:
        raise ValueError("say which entries to remove: an age, a size budget or all of them")
    found = entries(names, now)
    doomed = select(found, older_than_s=older_than_s, max_bytes=max_bytes,
                    everything=everything, now=now)
    removed, in_use = [], []
    for e in doomed:
        if dry_run or _remove(e.path):
            removed.append(e)
        elif e.path.exists():
            in_use.append(e)
    gone = {e.path for e in removed}
    left = [e for e in found if e.path not in gone]
    return {"removed": [str(e.path) for e in removed],
            "freed_bytes": sum(e.bytes for e in removed),
            "in_use": [str(e.path) for e in in_use], "dry_run": dry_run,
            "left_entries": len(left), "left_bytes": sum(e.bytes for e in left)}
