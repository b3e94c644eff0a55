"""Regenerate docs/images/render_frame.png and docs/images/viewer.png with the project's own commands.

    python docs/images/make_images.py [--frame 150] [--keep DIR]

1. ``htd-refine demo`` (built-in example, no licensed files) writes demo.mp4 and view.html;
2. one frame of demo.mp4, decoded with PyAV, becomes render_frame.png;
3. view.html opened from file:// in headless Debian Chromium (Selenium), at the same frame,
   gives viewer.png.
"""
from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frame", type=int, default=150)
    ap.add_argument("--keep", help="keep the demo outputs in this folder")
    args = ap.parse_args()
    from PIL import Image

    from htd_refine.cli import main as cli
    from htd_refine.io.video import open_video

    out = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="htd-images-"))
    assert cli(["demo", "--out", str(out), "--quiet"]) == 0
    for i, img in enumerate(open_video(out / "demo.mp4").frames(args.frame, args.frame + 1)):
        Image.fromarray(img).save(HERE / "render_frame.png", optimize=True)
    print(f"wrote {HERE / 'render_frame.png'}")

    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    for f in (
        "--headless=new",
        "--use-gl=angle",
        "--use-angle=swiftshader",
        "--enable-unsafe-swiftshader",
        "--no-sandbox",
        "--disable-dev-shm-usage",
        "--window-size=1280,900",
        "--hide-scrollbars",
    ):
        opts.add_argument(f)
    opts.binary_location = shutil.which("chromium") or shutil.which("chromium-browser")
    d = webdriver.Chrome(service=Service(shutil.which("chromedriver")), options=opts)
    try:
        d.get((out / "view.html").resolve().as_uri())
        for _ in range(200):
            if d.execute_script("return document.body.dataset.ready") == "1":
                break
            time.sleep(0.1)
        d.execute_script(f"viewer.setFrame({args.frame})")
        time.sleep(1.0)
        d.save_screenshot(str(HERE / "viewer.png"))
    finally:
        d.quit()
    print(f"wrote {HERE / 'viewer.png'}")
    if not args.keep:
        shutil.rmtree(out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
