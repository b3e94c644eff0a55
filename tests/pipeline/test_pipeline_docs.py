"""docs/api.md and the README's Python example run as written (issue 23: "a user can call the library").

The ```python blocks are run in order, in one namespace, in a temporary folder holding a small
GVHMR output (``run/hmr4d_results.pt``, made by :func:`selfmade.gvhmr_folder`): no ../shared needed.
"""
from __future__ import annotations

import re
from pathlib import Path

import pytest

from tests.helpers.selfmade import gvhmr_folder

ROOT = Path(__file__).resolve().parents[2]


def python_blocks(md: Path) -> list:
    return re.findall(r"^```python\n(.*?)^```", md.read_text(), flags=re.S | re.M)


def run_blocks(md: Path, folder: Path, monkeypatch) -> dict:
    blocks = python_blocks(md)
    assert blocks, f"{md} has no ```python block"
    gvhmr_folder(folder / "run", n=40)
    monkeypatch.chdir(folder)
    ns: dict = {"__name__": "__doc_example__"}
    for i, code in enumerate(blocks):
        exec(compile(code, f"{md.name}[block {i + 1}]", "exec"), ns)  # noqa: S102 (our own docs)
    return ns


@pytest.mark.parametrize("doc", ["docs/api.md", "README.md"])
def test_python_examples_run(doc, tmp_path, monkeypatch):
    import torch

    torch.set_num_threads(1)
    ns = run_blocks(ROOT / doc, tmp_path, monkeypatch)
    res = ns["res"]
    assert (tmp_path / "refined.npz").is_file() and (tmp_path / "refined.bvh").is_file()
    assert (tmp_path / "dynamics.png").stat().st_size > 1000
    assert res.people[0].sequence.num_frames == 40 and res.metrics["energy_final"] <= res.metrics["energy_initial"]
