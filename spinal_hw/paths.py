"""Where spinal-hw finds the data it ships and where it keeps its caches.

Bundled data is package data of :mod:`spinal_hw` (``spinal_hw/configs/``), read through
:mod:`importlib.resources`, so that a tool installed from the wheel finds it without a
checkout:

``configs/<name>.yaml``             the configs (``--config compact`` names one, see
                                    :func:`config_path`)
``configs/devices.yaml``            FPGA device capacities (estimate, size)
``configs/resources/``              the resource-model calibration
``configs/energy/<family>.yaml``    energy coefficients per device family
``configs/mappings/*.yaml``         dataset mappings of the LeRobot reader
``policies/compact.pt``             the default policy of ``cosim`` (``make policy``)
``data/sample/``                    the recorded sample, LeRobot v2.1 (``make sample``)

Caches (synthesis results, generated Verilog, Verilator builds; :data:`CACHES` lists them)
live under ``$SPINAL_HW_CACHE``, else the platform cache directory
``$XDG_CACHE_HOME/spinal-hw``, else ``~/.cache/spinal-hw``; ``make test`` sets
``SPINAL_HW_CACHE`` to the checkout's ``build/``. Two of them have a variable of their own
that moves only them. They are content-keyed, so any entry may be removed at any time
(``spinal-hw cache clean``, :mod:`spinal_hw.cache`).

A directory ``spinal-hw generate`` wrote is found by its description, the ``<top>.json``
that names its own top (:func:`design_description`); an artifact directory ``spinal-hw
quantize`` wrote by its manifest (:data:`ARTIFACT_MANIFEST`, :func:`is_artifact_dir`), which
every writer of :mod:`spinal_hw.fsutil` keeps its outputs out of.

This module is the foundation: it imports nothing of the project.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

__all__ = ["ARTIFACT_FORMAT", "ARTIFACT_MANIFEST", "CACHES", "CACHE_ENV", "CALIBRATION_FILE",
           "CONFIGS", "DEVICES_FILE", "ENERGY_DIR", "MAPPINGS_DIR", "POLICY", "SAMPLE", "Cache",
           "bundled", "bundled_configs", "cache_dir", "cache_spec", "config_path",
           "design_description", "is_artifact_dir"]

#: The environment variable that moves every cache of the tool.
CACHE_ENV = "SPINAL_HW_CACHE"


@dataclass(frozen=True)
class Cache:
    """One cache of the tool: a folder of entries, each a file or folder keyed by content.

    Attributes
    ----------
    name : str
        Its folder under the caches' root, and its name in ``spinal-hw cache``.
    holds : str
        What its entries are, for a reader of ``spinal-hw cache``.
    entry : str
        A regular expression that every entry's name matches in full (the cache's keys):
        :mod:`spinal_hw.cache` never counts or removes anything else there, so that a cache
        pointed at a folder of the user's own loses nothing of it.
    env : str, optional
        The environment variable that moves this cache alone.
    groups : tuple of (str, str)
        Sub-folders whose children are entries (the simulator's run folders), and the
        pattern of those children's names.
    """

    name: str
    holds: str
    entry: str
    env: str | None = None
    groups: tuple[tuple[str, str], ...] = ()

    def moved(self) -> str | None:
        """:attr:`env` when it is set (and so moves this cache), else ``None``."""
        return self.env if self.env and os.environ.get(self.env) else None


#: Every cache, by name. :func:`cache_dir` names no other, so that ``spinal-hw cache`` sees
#: them all.
CACHES = {c.name: c for c in (
    # KIND-TOP-KEY (sim/runner.py, sim/compiled.py); a run folder is mkdtemp's TOP-XXXXXXXX
    Cache("sim", "simulator builds (Icarus, Verilator) and cocotb run folders",
          r".+-[0-9a-f]{16}", env="SPINAL_SIM_CACHE", groups=(("runs", r".+-[a-z0-9_]{8}"),)),
    Cache("gen", "generated accelerator Verilog and memory images", r"[0-9a-f]{32}",
          env="SPINAL_GEN_CACHE"),
    Cache("gen-axi", "generated AXI-shell Verilog", r"[0-9a-f]{32}"),
    Cache("estimate", "Yosys syntheses and nextpnr runs", r"[0-9a-f]{64}"),
)}

#: The file of an artifact directory that lists (and hashes) every other file in it
#: (:mod:`quantize.artifact`), and its ``format`` field: here, below the quantiser, so that
#: the output checks of :mod:`spinal_hw.fsutil` recognise an artifact by the same rule.
ARTIFACT_MANIFEST = "manifest.json"
ARTIFACT_FORMAT = "spinal-hw-artifact"


def bundled(*parts: str) -> Path:
    """The file or directory ``parts`` shipped in the :mod:`spinal_hw` package.

    pip installs a wheel unpacked, so package data is a plain file: the tools hand these
    paths to YAML readers, Yosys and error messages as they are.
    """
    return Path(os.fspath(resources.files(__package__ or "spinal_hw").joinpath(*parts)))


CONFIGS = bundled("configs")
DEVICES_FILE = CONFIGS / "devices.yaml"
CALIBRATION_FILE = CONFIGS / "resources" / "calibration.json"
ENERGY_DIR = CONFIGS / "energy"
MAPPINGS_DIR = CONFIGS / "mappings"
#: The policy ``cosim`` runs without ``--policy``.
POLICY = bundled("policies", "compact.pt")
#: The recording ``cosim`` and ``train`` read without ``--dataset``.
SAMPLE = bundled("data", "sample")


def bundled_configs() -> list[str]:
    """Names of the shipped configs (``compact``, ...), sorted."""
    return sorted(p.stem for p in CONFIGS.glob("*.yaml") if p != DEVICES_FILE)


def config_path(name: str | Path) -> Path:
    """The config file ``name`` names: a path as given, or a shipped config by its name.

    A name without a directory that is no existing file, such as ``compact`` or
    ``compact.yaml``, is the shipped ``configs/compact.yaml`` when there is one (a directory
    of that name is no file: ``mkdir compact`` does not hide the shipped config); anything
    else is returned unchanged, so that a missing file is reported under the name typed.
    """
    path = Path(name)
    if path.is_file() or path.parent != Path("."):
        return path
    stem = path.name.removesuffix(".yaml")
    shipped = CONFIGS / f"{stem}.yaml"
    return shipped if stem in bundled_configs() else path


def cache_spec(name: str) -> Cache:
    """The cache ``name`` of :data:`CACHES`.

    Raises
    ------
    ValueError
        ``name`` is not in :data:`CACHES`.
    """
    if name not in CACHES:
        raise ValueError(f"unknown cache {name!r}: expected one of {', '.join(CACHES)}")
    return CACHES[name]


def cache_dir(name: str | None = None) -> Path:
    """The cache ``name`` of :data:`CACHES` (not created), or without a name the caches'
    root: ``$SPINAL_HW_CACHE``, else ``$XDG_CACHE_HOME/spinal-hw``, else
    ``~/.cache/spinal-hw``. A cache with its own variable (:attr:`Cache.env`) is there when
    it is set.

    Raises
    ------
    ValueError
        ``name`` is not in :data:`CACHES`.
    """
    if name is not None:
        own = cache_spec(name).moved()
        if own:
            return Path(os.environ[own])
    root = os.environ.get(CACHE_ENV)
    if not root:
        # The XDG base directory spec ignores a relative $XDG_CACHE_HOME.
        xdg = os.environ.get("XDG_CACHE_HOME", "")
        root = str(Path(xdg if os.path.isabs(xdg) else Path.home() / ".cache") / "spinal-hw")
    return Path(root) if name is None else Path(root) / name


def design_description(directory: str | Path, prefer: str | None = None
                       ) -> tuple[Path, dict[str, Any]] | None:
    """The description of the design generated in ``directory`` and its contents: the
    ``<top>.json`` whose ``top`` is its own stem (``spinal_accel.json``, or
    ``foo_accel.json`` of ``generate --name foo``); the file named ``prefer`` is tried
    first. None when no readable JSON there names itself (or ``directory`` cannot be
    listed): a JSON file of another kind beside it is not taken for one."""
    try:
        candidates = sorted(Path(directory).glob("*.json"),
                            key=lambda path: (path.name != prefer, path.name))
    except OSError:
        return None
    for candidate in candidates:
        try:
            info = json.loads(candidate.read_text())
        except (OSError, ValueError):
            continue
        if isinstance(info, dict) and info.get("top") == candidate.stem:
            return candidate, info
    return None


def is_artifact_dir(path: str | Path) -> bool:
    """Whether ``path`` holds an :data:`ARTIFACT_MANIFEST` of :data:`ARTIFACT_FORMAT` (any
    version): an artifact directory, whose manifest lists every file in it, so that a file
    added there makes every later load refuse it. Only a directory with a file of that
    name is read."""
    manifest = Path(path) / ARTIFACT_MANIFEST
    try:
        if not manifest.is_file():
            return False
        info = json.loads(manifest.read_text())
    except (OSError, ValueError):
        return False
    return isinstance(info, dict) and info.get("format") == ARTIFACT_FORMAT
