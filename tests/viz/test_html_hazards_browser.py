"""The viewer in Chromium with every script-state hazard in its title, labels and file names (issue 26, item 11).

Each page must still work: as many script elements as the template has, data that parses and carries the
hazard text back, the viewer started, no console error, the canvas not blank. Skips like
tests/viz/test_html_browser.py where chromium, chromedriver or selenium is missing.
"""
import time

import numpy as np
import pytest

from tests.helpers.browser import _canvas, _settle
from tests.helpers.hazards import HAZARDS, _page, plain_pages


@pytest.mark.parametrize("i", range(len(HAZARDS)))
def test_viewer_with_a_hazard_in_chromium(driver, tmp_path, i):
    d = driver
    count = "return document.querySelectorAll('script:not([type=module]):not([type=importmap])').length"
    plain = []
    for page in plain_pages(tmp_path):
        d.get(page.as_uri())
        plain.append(d.execute_script(count))
    for page, n_plain in zip(_page(tmp_path, HAZARDS[i], i)[:2], plain):
        d.get(page.as_uri())
        for _ in range(150):
            if d.execute_script("return document.body.dataset.ready") == "1":
                break
            time.sleep(0.1)
        logs = d.get_log("browser")
        assert d.execute_script("return document.body.dataset.ready") == "1", f"viewer did not start: {logs}"
        assert not [e for e in logs if e.get("level") == "SEVERE"], logs
        # the parser saw the script elements of the same page without the hazard (the loaders add module scripts)
        assert d.execute_script(count) == n_plain
        data = d.execute_script("return JSON.parse(document.getElementById('htd-data').textContent)")
        texts = [m["label"] for m in data["motions"]] + [data["title"]]
        assert any(HAZARDS[i] in t for t in texts), texts
        assert d.execute_script("return viewer.numFrames") == 20
        _settle(d)
        a = _canvas(d)
        assert a.std() > 8 and len(np.unique(a.reshape(-1, 3), axis=0)) > 50, "canvas is blank"
