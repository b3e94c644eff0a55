"""The tests mirror the package: tests/<package path>/test_<module>[_<topic>].py, so a new test has one place.

* a folder under tests/ names a package of src/htd_refine (tests/io/readers <-> htd_refine/io/readers) and is a
  package itself (``__init__.py``: pytest imports tests.io.readers.test_wham, and basenames repeat across folders);
* a test file in it is named after a module or sub-package of that package, or the package itself, optionally
  followed by a topic: tests/optim/test_scale_guard.py tests optim/scale.py, tests/cues/pva/test_pva_pipeline.py
  the pva package;
* at the top level: the package's top-level modules (tests/test_cli_startup.py) and tests of the repository itself
  (tests/test_repo_*.py); a top-level package has its folder;
* shared builders live in tests/helpers/ (any name), shared fixtures in conftest.py.
"""
from pathlib import Path

TESTS = Path(__file__).resolve().parent
PKG = TESTS.parent / "src" / "htd_refine"
HELPERS = "helpers"


def _names(package: Path) -> tuple[set, set]:
    """Module and sub-package names directly inside ``package``."""
    mods = {p.stem for p in package.glob("*.py") if p.name != "__init__.py"}
    pkgs = {p.name for p in package.iterdir() if p.is_dir() and (p / "__init__.py").exists()}
    return mods, pkgs


def _named_after(name: str, candidates: set) -> bool:
    return any(name == c or name.startswith(c + "_") for c in candidates)


def layout_problems(tests: Path = TESTS, pkg: Path = PKG) -> list[str]:
    problems = []
    for d in sorted(p for p in tests.rglob("*") if p.is_dir() and p.name != "__pycache__"):
        rel = d.relative_to(tests)
        if rel.parts[0] == HELPERS:
            continue
        if not (pkg / rel / "__init__.py").exists():
            problems.append(f"tests/{rel}/: no package htd_refine.{'.'.join(rel.parts)} (move its tests to the folder "
                            "of the package they test, or builders to tests/helpers/)")
        if not (d / "__init__.py").exists():
            problems.append(f"tests/{rel}/: no __init__.py (test folders are packages: basenames repeat)")
    if not (tests / "__init__.py").exists():
        problems.append("tests/: no __init__.py")
    for f in sorted(tests.rglob("*.py")):
        rel = f.relative_to(tests)
        if rel.parts[0] == HELPERS or f.name in ("__init__.py", "conftest.py"):
            continue
        if not f.name.startswith("test_"):
            problems.append(f"tests/{rel}: not a test file (builders go to tests/helpers/, fixtures to conftest.py)")
            continue
        name = f.stem[len("test_"):]
        package = pkg.joinpath(*rel.parts[:-1])
        if not package.is_dir():
            continue  # reported with its folder
        mods, pkgs = _names(package)
        if len(rel.parts) == 1:  # top level: top-level modules, or the repository itself
            ok = _named_after(name, mods | {"repo"})
            hint = "a top-level module of htd_refine (" + ", ".join(sorted(mods)) + ") or repo; packages have folders"
        else:
            ok = _named_after(name, mods | pkgs | {package.name})
            hint = f"a module of htd_refine.{'.'.join(rel.parts[:-1])} (" + ", ".join(sorted(mods | pkgs)) + ")"
        if not ok:
            problems.append(f"tests/{rel}: test_<name>.py must name {hint}")
    return problems


def test_tests_mirror_the_package():
    problems = layout_problems()
    assert not problems, "tests outside the mirrored layout:\n" + "\n".join(problems)


def test_the_layout_check_can_fail(tmp_path):
    """A misplaced file, a folder that names no package and a folder without __init__.py are each reported."""
    pkg = tmp_path / "src" / "htd_refine"
    for d in ("", "io", "io/readers"):
        (pkg / d).mkdir(parents=True, exist_ok=True)
        (pkg / d / "__init__.py").write_text("")
    (pkg / "cli.py").write_text("")
    (pkg / "io" / "npz.py").write_text("")
    (pkg / "io" / "readers" / "wham.py").write_text("")
    tests = tmp_path / "tests"
    good = ["__init__.py", "test_cli.py", "test_repo_layout.py", "io/__init__.py", "io/test_npz.py",
            "io/test_readers.py", "io/readers/__init__.py", "io/readers/test_wham_joblib.py", "io/conftest.py",
            "helpers/__init__.py", "helpers/walks.py"]
    for f in good:
        (tests / f).parent.mkdir(parents=True, exist_ok=True)
        (tests / f).write_text("")
    assert layout_problems(tests, pkg) == []
    bad = {"test_io_npz.py": "test_io_npz.py", "io/test_gvhmr.py": "io/test_gvhmr.py",
           "io/builders.py": "io/builders.py", "optim/__init__.py": "tests/optim/",
           "io/readers/nested/test_x.py": "nested/: no package"}
    for f in bad:
        (tests / f).parent.mkdir(parents=True, exist_ok=True)
        (tests / f).write_text("")
    problems = "\n".join(layout_problems(tests, pkg))
    for f, shown in bad.items():
        assert shown in problems, (f, problems)
    assert "nested/: no __init__.py" in problems
