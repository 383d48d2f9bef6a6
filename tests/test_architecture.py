"""The house plan, held: imports point only down the floors, modules stay small, kernels
read their structures by name, and the users' folders install under ``ewb_mj``."""

from __future__ import annotations

import ast
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: The floors, bottom first: a module may import its own floor and those below.
FLOORS = {
    "ewb_mj.files": 0,
    "ewb_mj.model": 1,
    "ewb_mj.plants": 2,
    "ewb_mj.controllers": 3,
    "ewb_mj.loop": 4,
    "ewb_mj.studies": 5,
    "ewb_mj.viz": 5,  # beside the studies
    "ewb_mj.cli": 6,
    "ewb_mj.__main__": 7,
}
#: Folders holding the package: the two the users asked for install under ewb_mj.
PACKAGE_FOLDERS = {"ewb_mj": "ewb_mj", "controllers": "ewb_mj.controllers", "viz": "ewb_mj.viz"}


def _modules() -> dict[str, Path]:
    out = {}
    for folder, package in PACKAGE_FOLDERS.items():
        for path in sorted((ROOT / folder).rglob("*.py")):
            if "__pycache__" in path.parts:
                continue
            parts = list(path.relative_to(ROOT / folder).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join([package, *parts])] = path
    return out


def _floor(module: str) -> int | None:
    for prefix, floor in FLOORS.items():
        if module == prefix or module.startswith(prefix + "."):
            return floor
    return None


def _imports(path: Path, module: str) -> list[tuple[int, str]]:
    """(line, imported module) of every import in a file, function-local ones included."""
    tree = ast.parse(path.read_text(), filename=str(path))
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                name = ".".join(base + ([node.module] if node.module else []))
            else:
                name = node.module or ""
            found.append((node.lineno, name))
            # ``from ewb_mj import loop`` imports the floor ``ewb_mj.loop``
            if name == "ewb_mj":
                found += [(node.lineno, f"ewb_mj.{alias.name}") for alias in node.names]
    return found


def test_every_module_is_on_a_floor():
    stray = [m for m in _modules() if m != "ewb_mj" and _floor(m) is None]
    assert not stray, f"modules outside the floor plan: {stray}"


def test_imports_point_only_down_the_floors():
    upward = []
    for module, path in _modules().items():
        own = _floor(module)
        for line, imported in _imports(path, module):
            if not imported.startswith("ewb_mj"):
                continue
            if imported.split(".")[0:1] == ["ewb_mj"] and imported not in ("ewb_mj",) and module == "ewb_mj":
                upward.append(f"{path.relative_to(ROOT)}:{line}: the package's __init__ imports {imported}")
                continue
            target = _floor(imported)
            if own is not None and target is not None and target > own:
                upward.append(f"{path.relative_to(ROOT)}:{line}: {module} (floor {own}) imports {imported} "
                              f"(floor {target})")
    assert not upward, "imports pointing up a floor:\n" + "\n".join(upward)


def test_the_walk_sees_an_upward_import(tmp_path):
    """The checker itself: a controller importing the loop is caught."""
    bad = tmp_path / "bad.py"
    bad.write_text("def f():\n    from ewb_mj.loop.runner import run_closed_loop\n")
    imports = _imports(bad, "ewb_mj.controllers.bad")
    assert (2, "ewb_mj.loop.runner") in imports
    assert _floor("ewb_mj.loop.runner") > _floor("ewb_mj.controllers.bad")


@pytest.mark.parametrize("folder", list(PACKAGE_FOLDERS))
def test_no_module_above_600_lines(folder):
    long = {str(p.relative_to(ROOT)): n for p in (ROOT / folder).rglob("*.py")
            if (n := len(p.read_text().splitlines())) > 600}
    assert not long, f"modules above 600 lines: {long}"


#: The files with compiled kernels (the numba cache key lists the same).
def _kernel_files() -> list[Path]:
    import ewb_mj

    return [ROOT / name for name in ewb_mj._KERNEL_SOURCES]


def test_no_positional_index_into_a_kernel_structure():
    pattern = re.compile(r"\b(inner|cfg|arrays|run|index|config|_config|state)\[[0-9]+\]")
    hits = []
    for path in _kernel_files():
        for n, line in enumerate(path.read_text().splitlines(), 1):
            if pattern.search(line):
                hits.append(f"{path.relative_to(ROOT)}:{n}: {line.strip()}")
    assert not hits, "positional indices into kernel structures:\n" + "\n".join(hits)


def test_kernel_cache_key_lists_every_file_with_kernels():
    """A file with an njit kernel that is not in the cache key would keep a stale cache."""
    import ewb_mj

    listed = {ROOT / name for name in ewb_mj._KERNEL_SOURCES}
    with_kernels = {p for folder in PACKAGE_FOLDERS for p in (ROOT / folder).rglob("*.py")
                    if "numba.njit" in p.read_text() and "__pycache__" not in p.parts}
    assert with_kernels <= listed, f"kernels outside the cache key: {sorted(map(str, with_kernels - listed))}"
    assert all(p.is_file() for p in listed)


def test_users_folders_install_under_ewb_mj(tmp_path):
    """``controllers`` and ``viz`` are not generic top-level import names."""
    code = ("import importlib.util as u, sys; "
            "print(u.find_spec('controllers') is None, u.find_spec('viz') is None, "
            "u.find_spec('ewb_mj.controllers') is not None, u.find_spec('ewb_mj.viz') is not None)")
    proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["True", "True", "True", "True"]


def test_each_command_module_is_named_as_its_command():
    import argparse
    import importlib

    from ewb_mj.cli.main import COMMAND_MODULES

    for name in COMMAND_MODULES:
        parser = argparse.ArgumentParser()
        sub = parser.add_subparsers()
        importlib.import_module(name).register(sub)
        assert list(sub.choices) == [name.rsplit(".", 1)[1].replace("_", "-")], name


def test_a_new_kernel_cache_prunes_all_but_the_last_few(tmp_path):
    """Each kernel-source change leaves a numba-<hash> cache behind: a new one removes all
    but the two most recently written, and nothing else beside them."""
    import os

    from ewb_mj import prune_kernel_caches

    folders = [tmp_path / f"numba-{i:016x}" for i in range(5)]
    for age, folder in enumerate(reversed(folders)):  # folders[0] oldest
        (folder / "sub").mkdir(parents=True)
        (folder / "sub" / "k.nbi").write_bytes(b"x")
        os.utime(folder, (1e9 + 100 * (5 - age), 1e9 + 100 * (5 - age)))
    other = tmp_path / "module.cpython-311.pyc"
    other.write_bytes(b"pyc")
    removed = prune_kernel_caches(tmp_path / "numba-ffffffffffffffff")
    assert sorted(removed) == sorted(folders[:3])
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([folders[3].name, folders[4].name, other.name])
