"""Looks at Rerun's web viewer as a person would: opens it once in headless Chromium (Playwright)
and, stage by stage as told on stdin, waits until the picture shows what the stage wants, then
saves it.

    screenshot.py URL [--size WxH] [--min-pixels N] [--min-changed N] [--max-scene N]
                  [--timeout S] [--settle S]

Each line on stdin is one stage, a JSON object {"out": "PNG", "until": WHAT, "then": [CMD...]}:
  shown    the robot shows: at least --min-pixels robot pixels in the 3-D view;
  cleared  the robot shows and at most --max-scene pixels of the scene's fixtures (the ladder's
           grey-blue) are left: the view dropped a scene hubod no longer runs;
  moved    with the picture at the stage's start as the baseline, starts CMD (say, `hubo demo`)
           and waits until at least --min-changed robot pixels differ from it; CMD must then end
           successfully.
A stage polls a screenshot every 2 s, gives up after --timeout s, waits --settle s once it holds
and saves the picture either way (for a person to look at). For each stage one JSON line on
stdout: {"until", "found", "robot_pixels", "box": [x0, y0, x1, y1] of the robot's pixels or null,
"scene_pixels", "changed", "seconds", "file"}. Ends when stdin does; exits 1 if a stage failed.

The robot is drawn in hubo viz's robot colour (orange) and the fixtures in its grey-blue; a pixel
counts by hue, inside the 3-D view (the left three quarters, below the viewer's top bar).
"""

import argparse
import io
import json
import subprocess
import sys
import time

import numpy as np
from PIL import Image
from playwright.sync_api import sync_playwright

# As the probe ran it here: without the background-networking flags Chromium's connections are
# refused by this machine's closed network; SwiftShader renders WebGL without a GPU.
FLAGS = [
    "--no-sandbox",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-quic",
    "--no-first-run",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
]

# Height of the viewer's top bar and of its time panel, px.
TOP_BAR = 30
TIME_PANEL = 40


def masks(png: bytes) -> tuple[np.ndarray, np.ndarray]:
    """The robot's pixels (hubo-tools viz::ROBOT, lit or shaded) and the fixtures' (viz::FIXTURE:
    grey with a little blue; the force labels' strong blue and the floor's neutral grey are not)."""
    rgb = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(np.int32)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    robot = (r > 120) & (r - g > 40) & (g - b > 25)
    scene = (b - r >= 8) & (b - r <= 40) & (b - g >= 4) & (r < 200)
    view = np.zeros_like(robot)
    view[TOP_BAR:-TIME_PANEL, : rgb.shape[1] * 3 // 4] = True  # the viewer's own orange is above
    return robot & view, scene & view


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("url")
    p.add_argument("--min-pixels", type=int, default=2000)
    p.add_argument("--min-changed", type=int, default=500)
    p.add_argument("--max-scene", type=int, default=1000)
    p.add_argument("--timeout", type=float, default=240.0)
    p.add_argument("--settle", type=float, default=3.0)
    p.add_argument("--chromium", default="/usr/bin/chromium")
    p.add_argument("--size", default="1280x800", help="the window, px")
    a = p.parse_args()

    def poll(page, until, deadline):
        """Screenshots every 2 s until `until(robot, scene)`; the last picture and whether it held."""
        png = b""
        while time.monotonic() < deadline:
            time.sleep(2.0)
            png = page.screenshot(timeout=90_000)
            if until(*masks(png)):
                time.sleep(a.settle)
                return page.screenshot(timeout=90_000), True
        return png, False

    shown = lambda robot, scene: int(robot.sum()) >= a.min_pixels
    cleared = lambda robot, scene: shown(robot, scene) and int(scene.sum()) <= a.max_scene
    all_found = True
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=a.chromium, args=FLAGS)
        width, height = (int(v) for v in a.size.split("x"))
        page = browser.new_page(viewport={"width": width, "height": height}, device_scale_factor=1)
        page.goto(a.url)
        for line in sys.stdin:
            stage = json.loads(line)
            start = time.monotonic()
            deadline = start + a.timeout
            result = {"until": stage["until"]}
            if stage["until"] == "moved":
                first, _ = masks(page.screenshot(timeout=90_000))
                command = subprocess.Popen(stage["then"], stdout=subprocess.DEVNULL)
                moved = lambda robot, scene: (shown(robot, scene)
                                              and int((robot ^ first).sum()) >= a.min_changed)
                png, found = poll(page, moved, deadline)
                found = command.wait() == 0 and found and shown(first, None)
                result["changed"] = int((masks(png)[0] ^ first).sum()) if png else 0
            else:
                png, found = poll(page, cleared if stage["until"] == "cleared" else shown, deadline)
            with open(stage["out"], "wb") as f:
                f.write(png)
            robot, scene = masks(png) if png else (np.zeros((1, 1), bool),) * 2
            ys, xs = np.nonzero(robot)
            box = [int(xs.min()), int(ys.min()), int(xs.max()), int(ys.max())] if len(xs) else None
            all_found &= found
            print(json.dumps({**result, "found": found, "robot_pixels": int(robot.sum()), "box": box,
                              "scene_pixels": int(scene.sum()),
                              "seconds": round(time.monotonic() - start, 1), "file": stage["out"]}),
                  flush=True)
        browser.close()
    return 0 if all_found else 1


if __name__ == "__main__":
    sys.exit(main())
