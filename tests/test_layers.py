"""The import-layering contract (issue 12, point 3): no module imports a layer above its own.

Layers, bottom to top:

0. foundation: ``spinal_hw`` (the package), ``spinal_hw.{config,errors,paths,fsutil,cache}``
1. model and numerics: ``quantize.*``
2. generator and estimates: every other ``spinal_hw.*`` module
3. simulators: ``sim.*``
4. host runtime: ``neurovla_host.*``
5. commands: ``spinal_hw.cli`` and ``spinal_hw.cli.*``

A module's layer follows from its package and name (:func:`layer_of`), so a module added to a
package is placed without editing a list. The graph is read with :mod:`ast`, never by
importing: every ``import`` and ``from ... import`` counts, those inside functions, under
``if TYPE_CHECKING`` or in ``try`` blocks included, and relative imports are resolved against
the importing module's package.
"""

from __future__ import annotations

import ast
from collections.abc import Callable, Iterable
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: The packages whose modules the contract covers (those the wheel ships).
PACKAGES = ("spinal_hw", "quantize", "sim", "neurovla_host")

LAYER_NAMES = {0: "foundation", 1: "model and numerics", 2: "generator and estimates",
               3: "simulators", 4: "host runtime", 5: "commands"}

#: The foundation modules of ``spinal_hw`` (by their name under the package).
FOUNDATION = frozenset({"config", "errors", "paths", "fsutil", "cache"})


def layer_of(module: str) -> int | None:
    """The layer of the project module ``module`` (dotted name), ``None`` if it has none."""
    top, _, rest = module.partition(".")
    first = rest.split(".", 1)[0]
    if top == "spinal_hw":
        if not rest or first in FOUNDATION:
            return 0
        if first == "cli":
            return 5
        return 2
    return {"quantize": 1, "sim": 3, "neurovla_host": 4}.get(top)


def module_names(root: Path, packages: Iterable[str]) -> dict[str, Path]:
    """Every module of ``packages`` under ``root``: dotted name -> file (``__init__`` names
    its package)."""
    found = {}
    for package in packages:
        for path in sorted((root / package).rglob("*.py")):
            parts = path.relative_to(root).with_suffix("").parts
            if parts[-1] == "__init__":
                parts = parts[:-1]
            found[".".join(parts)] = path
    return found


def _resolve(importer: str, is_package: bool, node: ast.ImportFrom) -> str:
    """The absolute module that ``node`` (in ``importer``) imports from."""
    if node.level == 0:
        return node.module or ""
    base = importer.split(".") if is_package else importer.split(".")[:-1]
    base = base[:len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def imports_of(importer: str, path: Path, known: Iterable[str]) -> list[tuple[str, int]]:
    """``(imported module, line)`` for every import in ``path``, at any depth of the file.

    ``from a import b`` imports the module ``a.b`` when ``known`` has it, else ``a`` (``b``
    is then a name in ``a``).
    """
    known = set(known)
    is_package = path.name == "__init__.py"
    found = []
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            found += [(alias.name, node.lineno) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = _resolve(importer, is_package, node)
            for alias in node.names:
                sub = f"{base}.{alias.name}" if base else alias.name
                found.append((sub if sub in known else base, node.lineno))
    return found


def violations(root: Path, packages: Iterable[str] = PACKAGES,
               layer: Callable[[str], int | None] = layer_of) -> list[str]:
    """Each upward import (and each project module without a layer) under ``root``, as one
    line: ``file:line: module -> imported (layer X above layer Y)``."""
    packages = tuple(packages)
    modules = module_names(root, packages)
    problems = []
    for module, path in modules.items():
        own = layer(module)
        where = path.relative_to(root)
        if own is None:
            problems.append(f"{where}: {module} has no layer")
            continue
        for imported, line in imports_of(module, path, modules):
            if imported.split(".", 1)[0] not in packages:
                continue  # the standard library and third-party packages
            theirs = layer(imported)
            if theirs is None:
                problems.append(f"{where}:{line}: {module} -> {imported} (no layer)")
            elif theirs > own:
                problems.append(
                    f"{where}:{line}: {module} -> {imported} (layer {theirs} "
                    f"{LAYER_NAMES.get(theirs, '')} above layer {own} "
                    f"{LAYER_NAMES.get(own, '')})")
    return problems


def test_no_module_imports_a_layer_above_its_own():
    problems = violations(ROOT)
    assert not problems, "upward imports:\n" + "\n".join(problems)


def test_the_contract_covers_every_module_of_the_packages():
    modules = module_names(ROOT, PACKAGES)
    assert {"spinal_hw.errors", "quantize.flow", "sim.runner", "neurovla_host.cosim"} <= set(
        modules)
    assert all(layer_of(m) is not None for m in modules)


@pytest.mark.parametrize(("module", "layer"), [
    ("spinal_hw", 0), ("spinal_hw.config", 0), ("spinal_hw.errors", 0),
    ("spinal_hw.paths", 0), ("spinal_hw.fsutil", 0),
    ("quantize", 1), ("quantize.spinal", 1), ("quantize.flow", 1),
    ("spinal_hw.core", 2), ("spinal_hw.feed", 2), ("spinal_hw.estimate", 2),
    ("spinal_hw.estimate.synth", 2), ("spinal_hw.memimage", 2),
    ("sim", 3), ("sim.runner", 3), ("sim.tests_cocotb.proof_design", 3),
    ("neurovla_host.replay", 4), ("neurovla_host.expert", 4),
    ("spinal_hw.cli", 5), ("spinal_hw.cli.numerics", 5),
    ("bench", None), ("newpkg.thing", None),
])
def test_layers_follow_from_package_and_name(module, layer):
    assert layer_of(module) == layer


def _tree(root: Path, files: dict[str, str]) -> Path:
    for name, text in files.items():
        path = root / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return root


_CLEAN = {
    "spinal_hw/__init__.py": "",
    "spinal_hw/errors.py": "class SpinalError(Exception):\n    pass\n",
    "spinal_hw/config.py": "from .errors import SpinalError\nimport numpy\n",
    "quantize/__init__.py": "",
    "quantize/golden.py": "from spinal_hw.config import load_config\n",
    "spinal_hw/core.py": "from quantize import golden\nfrom . import config\n",
    "sim/__init__.py": "",
    "sim/runner.py": "import spinal_hw.core\n",
    "neurovla_host/__init__.py": "",
    "neurovla_host/cosim.py": "from sim.runner import run\n",
    "spinal_hw/cli/__init__.py": "from neurovla_host import cosim\nfrom . import hardware\n",
    "spinal_hw/cli/hardware.py": "from ..core import X\nfrom .. import estimate\n",
    "spinal_hw/estimate.py": "",
}


def test_the_checker_passes_a_tree_whose_imports_all_point_down(tmp_path):
    assert violations(_tree(tmp_path, _CLEAN)) == []


@pytest.mark.parametrize(("file", "text", "expected"), [
    # a plain import at module level
    ("spinal_hw/errors.py", "import quantize.golden\n",
     "spinal_hw.errors -> quantize.golden (layer 1 model and numerics above layer 0"),
    # inside a function, and a name imported from a module
    ("quantize/golden.py", "def f():\n    from spinal_hw.core import X\n",
     "quantize.golden -> spinal_hw.core (layer 2 generator and estimates above layer 1"),
    # a relative import resolved against the package: spinal_hw.config -> spinal_hw.core
    ("spinal_hw/config.py", "from .core import X\n",
     "spinal_hw.config -> spinal_hw.core (layer 2"),
    # `from package import module` names the module, not the package
    ("spinal_hw/core.py", "from spinal_hw import cli\n",
     "spinal_hw.core -> spinal_hw.cli (layer 5 commands above layer 2"),
    # a relative import in a package's __init__ is resolved against that package
    ("spinal_hw/__init__.py", "from .cli import main\n",
     "spinal_hw -> spinal_hw.cli (layer 5 commands above layer 0"),
    ("sim/runner.py", "if True:\n    try:\n        from neurovla_host.cosim import y\n"
     "    except ImportError:\n        pass\n",
     "sim.runner -> neurovla_host.cosim (layer 4 host runtime above layer 3"),
])
def test_the_checker_names_a_planted_upward_import(tmp_path, file, text, expected):
    problems = violations(_tree(tmp_path, {**_CLEAN, file: text}))
    assert len(problems) == 1 and expected in problems[0], problems
    assert problems[0].startswith(f"{file}:")


def test_the_checker_resolves_relative_imports_in_a_sub_package(tmp_path):
    tree = {**_CLEAN, "spinal_hw/estimate/__init__.py": "from . import synth\n",
            "spinal_hw/estimate/synth.py": "from .. import core\nfrom ..cli import hardware\n"}
    del tree["spinal_hw/estimate.py"]
    # `from ..cli` in spinal_hw.estimate.synth is spinal_hw.cli; `from .. import core` the
    # generator module spinal_hw.core, which is allowed
    problems = violations(_tree(tmp_path, tree))
    assert problems == ["spinal_hw/estimate/synth.py:2: spinal_hw.estimate.synth -> "
                        "spinal_hw.cli.hardware (layer 5 commands above layer 2 generator and "
                        "estimates)"]


def test_the_checker_fails_a_module_without_a_layer(tmp_path):
    tree = _tree(tmp_path, {**_CLEAN, "extra/__init__.py": "", "extra/tool.py": ""})
    problems = violations(tree, (*PACKAGES, "extra"))
    assert problems == ["extra/__init__.py: extra has no layer",
                        "extra/tool.py: extra.tool has no layer"]


def test_the_checker_fails_an_import_of_a_project_module_without_a_layer(tmp_path):
    def layer(module):
        return None if module == "sim.orphan" else layer_of(module)

    tree = _tree(tmp_path, {**_CLEAN, "sim/orphan.py": "",
                            "neurovla_host/cosim.py": "from sim import orphan\n"})
    problems = violations(tree, layer=layer)
    assert "sim/orphan.py: sim.orphan has no layer" in problems
    assert "neurovla_host/cosim.py:1: neurovla_host.cosim -> sim.orphan (no layer)" in problems
