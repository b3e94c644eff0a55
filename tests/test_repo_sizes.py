"""Small modules, short functions: no module of src/htd_refine over 500 lines, no function over 80.

The developers' guide asks for small modules with names that explain themselves; helpers were told the limits and
two files crossed them unseen (cues/predict.py at 519 lines, predict_from_keypoints at 81), so they are checked here.
"""
import ast
from pathlib import Path

PKG = Path(__file__).resolve().parent.parent / "src" / "htd_refine"
MAX_MODULE_LINES = 500
MAX_FUNCTION_LINES = 80


def size_problems(pkg: Path = PKG) -> list[str]:
    problems = []
    for f in sorted(pkg.rglob("*.py")):
        text = f.read_text()
        rel = f.relative_to(pkg.parent)
        n = len(text.splitlines())
        if n > MAX_MODULE_LINES:
            problems.append(f"{rel}: {n} lines (> {MAX_MODULE_LINES}: split it into modules named for what they do)")
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                length = node.end_lineno - node.lineno + 1
                if length > MAX_FUNCTION_LINES:
                    problems.append(f"{rel}:{node.lineno} {node.name}: {length} lines (> {MAX_FUNCTION_LINES})")
    return problems


def test_modules_and_functions_are_small():
    problems = size_problems()
    assert not problems, "too long:\n" + "\n".join(problems)


def test_the_size_check_can_fail(tmp_path):
    pkg = tmp_path / "htd_refine"
    pkg.mkdir()
    (pkg / "ok.py").write_text("def f():\n    return 1\n")
    assert size_problems(pkg) == []
    (pkg / "long_fn.py").write_text("def g():\n" + "    x = 1\n" * 80 + "    return x\n")
    (pkg / "big.py").write_text("x = 1\n" * 501)
    problems = size_problems(pkg)
    assert any("long_fn.py:1 g: 82 lines" in p for p in problems)
    assert any("big.py: 501 lines" in p for p in problems)
