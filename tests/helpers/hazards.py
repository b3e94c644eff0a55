"""Viewer pages with script-state hazards in titles, labels and file names (issue 26)."""
from __future__ import annotations

import re

HAZARDS = ["<!--<script>", "</script><img src=x onerror=alert(1)>", "<script>", "<!--", "]]></script -->", "&lt;\u2028"]


def _page(tmp_path, hazard, i=0):
    from htd_refine.io.npz import save_sequence_npz
    from tests.helpers.scenes import _seq

    d = tmp_path / f"h{i}"
    d.mkdir()
    name = re.sub(r"[/\x00]", "_", hazard)
    ref = d / f"{name}.npz"
    save_sequence_npz(ref, _seq(T=20, walk=1.0, kp=True))
    save_sequence_npz(d / "init.npz", _seq(T=20, walk=1.0, dx=0.5))
    out = d / "view.html"
    from htd_refine.cli import main

    assert (
        main(["view", str(ref), "--init", str(d / "init.npz"), "--init-label", f"init {hazard}", "-o", str(out)]) == 0
    )
    title_page = d / "view_title.html"
    assert main(["view", str(ref), "--title", f"title {hazard}", "-o", str(title_page)]) == 0
    return out, title_page, ref


def plain_pages(tmp_path):
    """The same two pages without a hazard: the script elements every page must have."""
    return _page(tmp_path, "plain", "plain")[:2]
