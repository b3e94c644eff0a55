"""Headless Chromium for the viewer tests: the binaries found, the flags, canvas pixels."""
import io
import shutil
import time

import numpy as np

CHROMIUM = next((p for p in map(shutil.which, ("chromium", "chromium-browser", "google-chrome")) if p), None)


DRIVER = shutil.which("chromedriver")


FLAGS = ("--headless=new", "--use-gl=angle", "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--no-sandbox",
         "--disable-dev-shm-usage", "--window-size=1000,760")


def _canvas(d):
    from PIL import Image

    png = d.find_element("css selector", "canvas.gl").screenshot_as_png
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)


def _settle(d):
    time.sleep(0.6)  # orbit damping settles and the next animation frame is drawn
