"""htd-refine view in a real browser: headless Debian Chromium driven by Selenium + chromedriver.

Skips with a message where chromium, chromedriver or selenium is missing (.ci/run installs them).
"""
import re
import time

import numpy as np

from htd_refine.cli import main
from htd_refine.io.npz import save_sequence_npz
from tests.helpers.browser import _canvas, _settle
from tests.helpers.scenes import _seq  # (the same synthetic person and camera)


def _html(tmp_path):
    save_sequence_npz(tmp_path / "refined.npz", _seq(T=40, walk=1.0, kp=True))
    save_sequence_npz(tmp_path / "init.npz", _seq(T=40, walk=1.0, dx=0.5))
    out = tmp_path / "view.html"
    assert main(["view", str(tmp_path / "refined.npz"), "--init", str(tmp_path / "init.npz"), "-o", str(out)]) == 0
    return out


def test_html_is_self_contained(tmp_path):
    text = _html(tmp_path).read_text(encoding="utf-8")
    assert not re.search(r"<script[^>]+src=", text), "no external scripts"
    assert not re.search(r"<link[^>]+href=\"(?!data:)", text), "no external styles/icons"
    assert "three.js" in text.lower() and "MIT" in text  # the vendored library keeps its licence header


def test_viewer_in_chromium(driver, tmp_path):
    d = driver
    d.get(_html(tmp_path).as_uri())
    for _ in range(150):
        if d.execute_script("return document.body.dataset.ready") == "1":
            break
        time.sleep(0.1)
    logs = d.get_log("browser")
    errors = [e for e in logs if e.get("level") == "SEVERE"]
    assert d.execute_script("return document.body.dataset.ready") == "1", f"viewer did not start: {logs}"
    assert not errors, f"console errors: {errors}"
    assert d.execute_script("return viewer.numFrames") == 40
    _settle(d)
    a = _canvas(d)
    assert a.std() > 8 and len(np.unique(a.reshape(-1, 3), axis=0)) > 50, "canvas is blank"

    slider = d.find_element("id", "slider")
    d.execute_script("arguments[0].value = 35; arguments[0].dispatchEvent(new Event('input'))", slider)
    _settle(d)
    b = _canvas(d)
    assert d.execute_script("return viewer.frame()") == 35
    assert "frame 35" in d.find_element("id", "frameLabel").text
    assert np.abs(a - b).mean() > 0.3, "moving the slider did not change the picture"

    box = d.find_element("css selector", "input[data-name='initialization']")
    box.click()
    _settle(d)
    c = _canvas(d)
    assert not box.is_selected()
    assert np.abs(b - c).mean() > 0.1, "hiding a motion did not change the picture"
    shot = tmp_path / "viewer.png"
    d.save_screenshot(str(shot))
    assert shot.stat().st_size > 10_000
    assert not [e for e in d.get_log("browser") if e.get("level") == "SEVERE"]


def _wait_ready(d, tries=300):
    for _ in range(tries):
        if d.execute_script("return document.body.dataset.ready") == "1":
            return True
        time.sleep(0.1)
    return False


def test_decimated_viewer_labels_video_frames(driver, tmp_path):
    """A motion longer than --max-frames is decimated: the timeline has fewer frames, the label video frames."""
    save_sequence_npz(tmp_path / "refined.npz", _seq(T=100, walk=1.0, kp=True))
    out = tmp_path / "view.html"
    assert main(["view", str(tmp_path / "refined.npz"), "-o", str(out), "--max-frames", "30"]) == 0
    d = driver
    d.get(out.as_uri())
    assert _wait_ready(d), d.get_log("browser")
    assert d.execute_script("return viewer.numFrames") == 25
    slider = d.find_element("id", "slider")
    d.execute_script("arguments[0].value = 10; arguments[0].dispatchEvent(new Event('input'))", slider)
    _settle(d)
    label = d.find_element("id", "frameLabel").text
    assert "frame 40 / 96" in label and "1.60 s" in label, label
    assert not [e for e in d.get_log("browser") if e.get("level") == "SEVERE"]
