"""The command over the tool's own caches: ``cache`` (:mod:`spinal_hw.cache`)."""

from __future__ import annotations

import argparse
import json
import re
import time

from .options import Command, json_arg, number

__all__ = ["COMMANDS", "Cache"]

_UNITS = {"": 1, "K": 1 << 10, "M": 1 << 20, "G": 1 << 30, "T": 1 << 40}


def _size(text: str) -> int:
    """``500M``, ``2G``, ``1.5GB``, ``4096``: bytes, with binary multiples."""
    match = re.fullmatch(r"\s*(\d+(?:\.\d*)?)\s*([KMGT]?)(?:i?B)?\s*", text, re.IGNORECASE)
    if not match:
        raise argparse.ArgumentTypeError(f"expected a size such as 500M or 2G, not {text!r}")
    return int(float(match[1]) * _UNITS[match[2].upper()])


def _show_bytes(n: int) -> str:
    for unit in ("TB", "GB", "MB", "KB"):
        scale = _UNITS[unit[0]]
        if n >= scale:
            return f"{n / scale:.1f} {unit}"
    return f"{n} B"


def _show_day(t: float | None) -> str:
    return "-" if t is None else time.strftime("%Y-%m-%d", time.localtime(t))


def render_summary(info: dict) -> str:
    """The table of :func:`spinal_hw.cache.summary`'s ``info``."""
    rows = [("cache", "entries", "size", "last used", "location")]
    for c in info["caches"]:
        where = c["path"] + (f"  (${c['env']})" if c["env"] else "")
        used = f"{_show_day(c['oldest_use'])}..{_show_day(c['newest_use'])}" \
            if c["entries"] else "-"
        rows.append((c["name"], str(c["entries"]), _show_bytes(c["bytes"]), used, where))
    rows.append(("all", str(sum(c["entries"] for c in info["caches"])),
                 _show_bytes(info["bytes"]), "", info["root"]))
    widths = [max(len(r[i]) for r in rows) for i in range(4)]
    lines = [f"{r[0]:<{widths[0]}}  {r[1]:>{widths[1]}}  {r[2]:>{widths[2]}}  "
             f"{r[3]:<{widths[3]}}  {r[4]}".rstrip() for r in rows]
    lines += [f"{c['name']}: {c['foreign']} other names in its folder, not the cache's: "
              f"never counted or removed" for c in info["caches"] if c["foreign"]]
    return "\n".join(lines)


def render_clean(out: dict) -> str:
    """The summary line of :func:`spinal_hw.cache.clean`'s ``out``."""
    verb = "would remove" if out["dry_run"] else "removed"
    line = (f"{verb} {len(out['removed'])} entries ({_show_bytes(out['freed_bytes'])}); "
            f"{'would leave' if out['dry_run'] else 'left'} {out['left_entries']} "
            f"({_show_bytes(out['left_bytes'])})")
    if out["in_use"]:
        line += f"; kept {len(out['in_use'])} in use by another process"
    return line


class Cache(Command):
    """``spinal-hw cache``: what each cache holds, and removing entries from them."""

    name = "cache"
    help = "the tool's caches: their size, and removing entries by age, size or all"
    description = ("Show each cache (simulator builds, generated Verilog, syntheses), where it "
                   "is, how many entries and how much room it holds, and when they were last "
                   "used; with `clean`, remove entries: those unused for --older-than days, "
                   "then the least recently used beyond --max-size, or --all. Every entry is "
                   "made again when a command needs it (a synthesis takes minutes). A "
                   "simulator build in use by another process is kept.")

    @staticmethod
    def add_arguments(p: argparse.ArgumentParser) -> None:
        from ..paths import CACHES

        p.add_argument("action", nargs="?", choices=("show", "clean"), default="show",
                       help="show (the default) or clean")
        p.add_argument("--cache", dest="caches", action="append", choices=tuple(CACHES),
                       help="only this cache (repeat for more; default all)")
        p.add_argument("--older-than", type=number(float, 0, what="a number of days"),
                       metavar="DAYS", help="clean: entries unused for more than DAYS days")
        p.add_argument("--max-size", type=_size, metavar="SIZE",
                       help="clean: then the least recently used until the rest fit in SIZE "
                            "(500M, 2G)")
        p.add_argument("--all", action="store_true", help="clean: every entry")
        p.add_argument("--dry-run", action="store_true",
                       help="clean: say what would go, remove nothing")
        json_arg(p)

    @staticmethod
    def run(args: argparse.Namespace) -> int:
        from .. import cache
        from ..errors import InputError

        picks = args.older_than is not None or args.max_size is not None or args.all
        if args.action == "show":
            if picks or args.dry_run:
                raise InputError("--older-than, --max-size, --all and --dry-run are options "
                                 "of `spinal-hw cache clean`")
            info = cache.summary(args.caches)
            print(json.dumps(info) if args.json else render_summary(info))
            return 0
        if not picks:
            raise InputError("cache clean: say which entries to remove: --older-than DAYS, "
                             "--max-size SIZE or --all")
        if args.all and (args.older_than is not None or args.max_size is not None):
            raise InputError("cache clean: --all removes every entry; give it alone, not "
                             "with --older-than or --max-size")
        out = cache.clean(args.caches, everything=args.all, dry_run=args.dry_run,
                          older_than_s=None if args.older_than is None
                          else args.older_than * 86400.0,
                          max_bytes=args.max_size)
        print(json.dumps(out) if args.json else render_clean(out))
        return 0


COMMANDS = (Cache,)
