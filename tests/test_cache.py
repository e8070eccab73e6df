"""The caches as a user sees them (spinal_hw/cache.py and ``spinal-hw cache``): sizes, last
use, and removing entries by age, by a size budget or all, never half an entry and never a
build another process holds."""

from __future__ import annotations

import fcntl
import json
import os
import shutil
import time

import pytest

from spinal_hw import cache, paths
from spinal_hw.cli import main
from spinal_hw.fsutil import cached_directory

DAY = 86400.0


def sim_key(top="a", n=1):
    """A simulator build's folder name: KIND-TOP-KEY."""
    return f"verilator-{top}-{n:016x}"


def key(n, width=32):
    """A content key as the generated-design caches name their entries (64 for syntheses)."""
    return f"{n:0{width}x}"


@pytest.fixture
def caches(tmp_path, monkeypatch):
    """An empty cache root with no cache moved on its own."""
    for spec in paths.CACHES.values():
        if spec.env:
            monkeypatch.delenv(spec.env, raising=False)
    monkeypatch.setenv(paths.CACHE_ENV, str(tmp_path / "caches"))
    return tmp_path / "caches"


def _entry(root, name, size=4096, age_days=0.0):
    """A cache entry folder ``root/name`` holding ``size`` bytes, last used ``age_days`` ago."""
    entry = root / name
    entry.mkdir(parents=True)
    (entry / "data").write_bytes(b"x" * size)
    when = time.time() - age_days * DAY
    os.utime(entry, (when, when))
    return entry


def test_the_summary_counts_entries_and_their_room_per_cache(caches):
    _entry(caches / "sim", sim_key(), size=100_000)
    _entry(caches / "sim" / "runs", "a-k3x_9qzp", size=10_000)
    (caches / "sim" / f".{sim_key()}.lock").touch()
    _entry(caches / "estimate", key(1, 64), size=50_000)
    info = cache.summary()
    by = {c["name"]: c for c in info["caches"]}
    assert list(by) == list(paths.CACHES)
    # the run folders are entries each, the lock file is bookkeeping
    assert (by["sim"]["entries"], by["estimate"]["entries"], by["gen"]["entries"]) == (2, 1, 0)
    assert by["sim"]["bytes"] >= 110_000 and by["estimate"]["bytes"] >= 50_000
    assert info["bytes"] == sum(c["bytes"] for c in info["caches"])
    assert by["gen"]["oldest_use"] is None and by["sim"]["path"] == str(caches / "sim")


def test_a_cache_with_its_own_variable_is_found_there(caches, tmp_path, monkeypatch):
    monkeypatch.setenv("SPINAL_SIM_CACHE", str(tmp_path / "elsewhere"))
    _entry(tmp_path / "elsewhere", sim_key())
    assert paths.cache_dir("sim") == tmp_path / "elsewhere"
    assert paths.cache_dir("gen") == caches / "gen"
    sim = cache.summary(["sim"])["caches"][0]
    assert (sim["entries"], sim["env"]) == (1, "SPINAL_SIM_CACHE")


def test_an_unknown_cache_name_is_refused(caches):
    with pytest.raises(ValueError, match="unknown cache 'simulator': expected one of sim, gen"):
        paths.cache_dir("simulator")
    with pytest.raises(ValueError, match="unknown cache 'nope'"):
        cache.entries(["nope"])


def test_age_removes_the_unused_and_a_budget_the_least_recently_used(caches):
    root = caches / "gen"
    old = _entry(root, key(1), age_days=40)
    mid = _entry(root, key(2), size=200_000, age_days=5)
    new = _entry(root, key(3), size=200_000, age_days=1)
    now = time.time()
    found = cache.entries(["gen"], now=now)
    pick = {e.path for e in cache.select(found, older_than_s=30 * DAY, now=now)}
    assert pick == {old}
    # 300 kB keeps the newest 200 kB entry only: the older of the two goes, then "old"
    pick = {e.path for e in cache.select(found, max_bytes=300_000, now=now)}
    assert pick == {mid, old}
    assert {e.path for e in cache.select(found, everything=True)} == {old, mid, new}
    out = cache.clean(["gen"], older_than_s=30 * DAY, max_bytes=300_000)
    assert sorted(out["removed"]) == sorted([str(mid), str(old)])
    assert new.is_dir() and not mid.exists() and not old.exists()
    assert out["left_entries"] == 1 and out["freed_bytes"] >= 200_000
    assert list(root.iterdir()) == [new]


def test_a_dry_run_names_what_would_go_and_removes_nothing(caches):
    entry = _entry(caches / "estimate", key(1, 64), age_days=10)
    out = cache.clean(everything=True, dry_run=True)
    assert out["removed"] == [str(entry)] and out["dry_run"] and entry.is_dir()


def test_clean_needs_a_way_to_pick(caches):
    with pytest.raises(ValueError, match="an age, a size budget or all of them"):
        cache.clean()


def test_a_served_entry_counts_as_used(caches):
    root = caches / "gen-axi"
    entry = cached_directory(root, key(1), "done.json",
                             lambda d: (d.mkdir(), (d / "done.json").write_text("1")))
    then = time.time() - 10 * DAY
    os.utime(entry, (then, then))
    cached_directory(root, key(1), "done.json", lambda d: pytest.fail("served, not remade"))
    assert time.time() - entry.stat().st_mtime < DAY
    assert cache.clean(["gen-axi"], older_than_s=5 * DAY)["removed"] == []


def test_a_build_whose_lock_another_process_holds_is_kept(caches):
    root = caches / "sim"
    busy = _entry(root, sim_key("busy"), age_days=3)
    idle = _entry(root, sim_key("idle"), age_days=3)
    (root / f".{sim_key('idle')}.lock").touch()
    with open(root / f".{sim_key('busy')}.lock", "a+") as held:
        fcntl.flock(held, fcntl.LOCK_EX)
        out = cache.clean(["sim"], everything=True)
    assert out["removed"] == [str(idle)] and out["in_use"] == [str(busy)]
    assert busy.is_dir() and not idle.exists()


def test_an_entry_whose_removal_is_cut_short_is_never_served_again(caches, monkeypatch):
    root = caches / "gen"
    entry = cached_directory(root, key(1), "done.json",
                             lambda d: (d.mkdir(), (d / "done.json").write_text("1")))

    def killed(path, *args, **kwargs):
        raise KeyboardInterrupt

    with monkeypatch.context() as patch, pytest.raises(KeyboardInterrupt):
        patch.setattr(shutil, "rmtree", killed)
        cache.clean(["gen"], everything=True)
    # renamed out of the cache before any file went: the next call makes it afresh
    assert not entry.exists()
    [left] = [p for p in root.iterdir()]
    assert left.name.startswith(cache.REMOVING)
    made = []
    cached_directory(root, key(1), "done.json",
                     lambda d: (made.append(d), d.mkdir(), (d / "done.json").write_text("1")))
    assert made
    # a day later the leftover is an entry, and a clean removes it
    then = time.time() - 2 * DAY
    os.utime(left, (then, then))
    assert str(left) in cache.clean(["gen"], older_than_s=DAY)["removed"]
    assert not left.exists() and (root / key(1) / "done.json").is_file()


@pytest.mark.parametrize("prefix", cache.SCRATCH)
def test_a_writers_fresh_scratch_folder_is_not_an_entry_and_a_stale_one_is(caches, prefix):
    root = caches / "estimate"
    scratch = root / f"{prefix}abc"
    scratch.mkdir(parents=True)
    (root / f".{key(1, 64)}.lock").touch()
    assert cache.entries(["estimate"]) == []
    then = time.time() - 2 * DAY
    os.utime(scratch, (then, then))
    assert [e.path for e in cache.entries(["estimate"])] == [scratch]


def test_what_the_cache_did_not_make_is_never_removed(caches, tmp_path, monkeypatch, capsys):
    # SPINAL_SIM_CACHE pointed at a folder of the user's own, by mistake
    mine = tmp_path / "work"
    monkeypatch.setenv("SPINAL_SIM_CACHE", str(mine))
    notes = mine / "notes.txt"
    _entry(mine, "thesis")
    mine.joinpath("notes.txt").write_text("keep me")
    _entry(mine / "runs", "not-a-run")
    build = _entry(mine, sim_key(), age_days=3)
    out = cache.clean(["sim"], everything=True)
    assert out["removed"] == [str(build)] and out["left_entries"] == 0
    assert notes.read_text() == "keep me" and (mine / "thesis" / "data").is_file()
    assert (mine / "runs" / "not-a-run").is_dir()
    [sim] = cache.summary(["sim"])["caches"]
    assert (sim["entries"], sim["foreign"]) == (0, 3)
    assert main(["cache", "--cache", "sim"]) == 0
    assert "sim: 3 other names in its folder, not the cache's" in capsys.readouterr().out


def test_the_command_shows_and_cleans(caches, capsys):
    _entry(caches / "sim", sim_key(), size=1 << 20, age_days=40)
    keep = _entry(caches / "estimate", key(1, 64), age_days=1)
    assert main(["cache"]) == 0
    table = capsys.readouterr().out.splitlines()
    assert table[0].split() == ["cache", "entries", "size", "last", "used", "location"]
    [sim] = [line for line in table if line.startswith("sim ")]
    assert sim.split()[1:4] == ["1", "1.0", "MB"]
    assert main(["cache", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["root"] == str(caches)
    assert main(["cache", "clean", "--older-than", "30", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["removed"] == [str(caches / "sim" / sim_key())] and keep.is_dir()
    assert main(["cache", "clean", "--all", "--cache", "estimate"]) == 0
    assert capsys.readouterr().out.startswith("removed 1 entries (")
    assert not keep.exists()


@pytest.mark.parametrize(("argv", "message"), [
    (["cache", "clean"], "say which entries to remove: --older-than DAYS, --max-size SIZE"),
    (["cache", "--all"], "are options of `spinal-hw cache clean`"),
    (["cache", "clean", "--all", "--older-than", "3"], "give it alone"),
    (["cache", "clean", "--max-size", "12Q"], "expected a size such as 500M or 2G, not '12Q'"),
    (["cache", "clean", "--older-than", "-1"], "must be >= 0, not -1"),
    (["cache", "--cache", "simulator"], "invalid choice: 'simulator'"),
])
def test_bad_cache_options_are_one_line_and_exit_2(caches, capsys, argv, message):
    try:
        status = main(argv)
    except SystemExit as exc:  # argparse's own checks
        status = exc.code
    assert status == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


@pytest.mark.parametrize(("text", "size"), [("4096", 4096), ("500M", 500 << 20),
                                            ("2G", 2 << 30), ("1.5GB", 3 << 29),
                                            ("64kib", 64 << 10)])
def test_sizes_take_binary_multiples(text, size):
    from spinal_hw.cli.caches import _size

    assert _size(text) == size


@pytest.mark.parametrize("where", ["root", "sim"])
def test_a_cache_that_is_a_file_is_one_line_naming_it(caches, monkeypatch, capsys, where):
    file = caches.parent / "a-file"
    file.write_text("mine")
    if where == "root":
        monkeypatch.setenv(paths.CACHE_ENV, str(file))
        variable = "SPINAL_HW_CACHE"
    else:
        monkeypatch.setenv("SPINAL_SIM_CACHE", str(file))
        variable = "SPINAL_SIM_CACHE"
    assert main(["cache", "clean", "--all"]) == 2
    assert capsys.readouterr().err == (
        f"spinal-hw cache: error: {file}: the sim cache's folder is a file, not a folder "
        f"(${variable} names where the caches are)\n")
    assert file.read_text() == "mine"
