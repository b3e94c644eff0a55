"""Every figure in the README has its command next to it (issue 24, "What must show").

A figure is a number with a unit (mm, %, s, px, MB, m/s, ...) or a count of tests (its paragraph must hold a command in
backticks: ``htd-refine ...``, ``python ...``, ``pip ...``, or link to a docs/ page whose figures carry theirs), or a
table row of decimals (the table, or one of the two paragraphs before it, its caption, must).
"""
from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FIGURE = re.compile(r"(?<![\w.])\d+(?:[.,]\d+)?\s?(?:mm|cm|%|s|px|MB|GB|m/s²?|ms|min)(?![\w/])|\b\d+ tests\b")
TABLE_FIGURES = re.compile(r"^\|.*\|\s*\d+\.\d+\s*\|")
COMMAND = re.compile(r"`(?:htd-refine|python|pip|\w+=\S+ python)\b[^`]*`|\]\(docs/[\w.]+\.md")


def _paragraphs(text: str) -> list[str]:
    text = re.sub(r"```.*?```", lambda m: "\n" * m.group(0).count("\n"), text, flags=re.S)  # code blocks: commands
    return [p for p in re.split(r"\n\s*\n", text) if p.strip()]


def figures_without_command(text: str) -> list[str]:
    """The paragraphs of ``text`` that hold a figure but no command (a table: nor its caption)."""
    paras, bad = _paragraphs(text), []
    for i, p in enumerate(paras):
        table = any(TABLE_FIGURES.match(line) for line in p.splitlines())
        if (table or FIGURE.search(p)) and not any(COMMAND.search(q) for q in paras[max(0, i - 2 * table): i + 1]):
            bad.append(p.strip()[:160])
    return bad


def test_the_check_finds_a_figure_without_its_command():
    assert figures_without_command("Intro.\n\nThe fit error is 27.5 mm on the pool.\n")
    assert not figures_without_command("Run `htd-refine bench --mocap M`: the fit error is 27.5 mm.\n")
    assert figures_without_command("Run `htd-refine bench --mocap M`.\n\nThe fit error is 27.5 mm.\n")
    assert not figures_without_command("`htd-refine demo` prints:\n\n| a | b |\n|---|---|\n| init | 76.30 |\n")
    assert not figures_without_command("See [results](docs/results.md): 27.5 mm.\n")
    assert figures_without_command("| a | b |\n|---|---|\n| init | 76.30 |\n")
    assert not figures_without_command("torch 2.13.0, CPython 3.11, CVPR 2026, COCO-17, 2-core\n")


def test_every_readme_figure_has_its_command():
    bad = figures_without_command((ROOT / "README.md").read_text())
    assert not bad, "README figures without a command next to them:\n" + "\n---\n".join(bad)
