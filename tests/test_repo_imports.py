"""The import contracts of pyproject.toml ([tool.importlinter], run by ``lint-imports`` in .ci/run) can fail.

On a copy of the package in tmp_path, an upward import (core importing the CLI) breaks the layers contract and
a cycle between two core modules breaks the no-cycles contract; without them neither message appears, and when
the real package keeps its contracts the copy passes. Skips without import-linter (pip install -e ".[test]").
"""
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

try:
    import tomllib
except ImportError:  # Python 3.10: import-linter depends on tomli there
    tomllib = pytest.importorskip("tomli")

REPO = Path(__file__).resolve().parents[1]
PKG = REPO / "src" / "htd_refine"
UPWARD = "htd_refine.core is not allowed to import htd_refine.cli"
CORE_CYCLE = "No cycles are allowed in htd_refine.core."


def _lint_imports():
    """The lint-imports script next to this Python (a venv's bin/), else on PATH."""
    return shutil.which("lint-imports", path=os.pathsep.join([str(Path(sys.executable).parent), os.environ["PATH"]]))


def _lint(src: Path, config: Path) -> subprocess.CompletedProcess:
    exe = _lint_imports()
    env = dict(os.environ, PYTHONPATH=str(src), COLUMNS="200")
    return subprocess.run([exe, "--config", str(config), "--no-cache"], capture_output=True, text=True, env=env,
                          cwd=src.parent, timeout=300)


@pytest.fixture(scope="module")
def package_copy(tmp_path_factory):
    if _lint_imports() is None:
        pytest.skip("the import contracts need import-linter (pip install import-linter; .[test] has it)")
    root = tmp_path_factory.mktemp("layers")
    src = root / "src"
    shutil.copytree(PKG, src / "htd_refine", ignore=lambda d, names: [n for n in names if not (
        n.endswith(".py") or (Path(d) / n).is_dir()) or n == "__pycache__"])
    config = root / "pyproject.toml"
    shutil.copy(REPO / "pyproject.toml", config)
    return src, config


def test_every_top_level_module_has_a_layer():
    """The layers contract names every package and module of htd_refine (import-linter checks only what it names)."""
    contracts = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["importlinter"]["contracts"]
    layers = next(c for c in contracts if c["type"] == "layers")["layers"]
    named = {m.strip(" ()").removeprefix("htd_refine.") for layer in layers for m in layer.replace(":", "|").split("|")}
    present = {p.stem for p in PKG.glob("*.py") if p.name != "__init__.py"}
    present |= {p.name for p in PKG.iterdir() if (p / "__init__.py").exists()}
    assert present - named == set(), f"give these a layer in pyproject.toml [tool.importlinter]: {present - named}"


def test_an_upward_import_and_a_cycle_break_the_contracts(package_copy):
    src, config = package_copy
    errors, progress = src / "htd_refine" / "core" / "errors.py", src / "htd_refine" / "core" / "progress.py"
    original = errors.read_text(), progress.read_text()
    before = _lint(src, config)
    assert "Contracts:" in before.stdout, before.stdout + before.stderr  # the contracts ran
    assert UPWARD not in before.stdout and CORE_CYCLE not in before.stdout
    try:
        upward = "from htd_refine.cli import main\n"  # the lowest layer importing the highest
        cycle = "from htd_refine.core import errors\n", "from htd_refine.core import progress\n"  # errors <-> progress
        errors.write_text(original[0] + upward + cycle[1])
        progress.write_text(original[1] + cycle[0])
        after = _lint(src, config)
    finally:
        errors.write_text(original[0])
        progress.write_text(original[1])
    assert after.returncode != 0
    assert UPWARD in after.stdout, after.stdout
    assert CORE_CYCLE in after.stdout, after.stdout
    if before.returncode == 0:  # the package keeps its contracts: only the injected imports broke them
        assert "0 broken" in before.stdout
