"""Screenshot of ``afmscan view RUN`` in headless Chromium (the figure in docs/figures/).

    python research/view_screenshot.py afmscan-out/cs20ng_grating_5um docs/figures/rerun_view.png

Starts ``afmscan view RUN --no-browser`` on a free port, loads the page in the Debian
``chromium`` through playwright (SwiftShader for WebGL), waits until two screenshots 10 s
apart are identical (the viewer has loaded everything and stopped changing; about 60 s on
a 2-core machine; with the replay playing, until the time limit), saves the last one and stops
the server. Without ``--seek`` the figure is the state the viewer opens in: playing the run
from its start. ``--seek F`` clicks
the time bar at fraction F of the run and pauses there (the bar's place on the page is that
of the 1920x1080 layout; the viewer ignores a time in the URL). ``--pause-after S`` lets it play
S seconds from the start once the recording has loaded, then pauses there.
"""

import argparse
import io
import socket
import subprocess
import sys
import time

import numpy as np
from PIL import Image
from playwright.sync_api import sync_playwright

ARGS = ["--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--ignore-gpu-blocklist",
        "--disable-background-networking", "--disable-component-update", "--disable-sync", "--no-first-run"]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("run")
    ap.add_argument("out")
    ap.add_argument("--size", default="1920x1080")
    ap.add_argument("--max-wait", type=float, default=240.0)
    ap.add_argument("--seek", type=float, default=None, help="fraction of the run to move the time cursor to")
    ap.add_argument("--pause-after", type=float, default=None,
                    help="seconds of playing (from the start) after the recording has loaded, then pause")
    a = ap.parse_args()
    w, h = (int(v) for v in a.size.split("x"))
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    proc = subprocess.Popen([sys.executable, "-c", "from afmscan.cli import main; main()", "view", a.run,
                             "--no-browser", "--port", str(port)], stdout=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        while "http://" not in line:                 # the note on slow loading comes first
            line = proc.stdout.readline()
        url = line.split(": ", 1)[1].split()[0]
        with sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path="/usr/bin/chromium", args=ARGS)
            page = browser.new_page(viewport={"width": w, "height": h})
            page.goto(url)
            if a.pause_after is not None:            # the recording is in (the viewer's state names it), play, pause
                t_load = time.monotonic()
                while time.monotonic() - t_load < a.max_wait and page.evaluate(
                        "() => { try { return window._handle.viewer_state().length } catch (e) { return 0 } }") < 200:
                    page.wait_for_timeout(1000)
                print(f"recording loaded after {time.monotonic() - t_load:.0f} s")
                page.wait_for_timeout(a.pause_after * 1000)
                page.mouse.click(26, h - 15)
            if a.seek is not None:                   # wait for the viewer, click the time bar, pause
                page.wait_for_timeout(60_000)
                page.mouse.click(w * (0.153 + 0.740 * a.seek), h - 15)
                page.wait_for_timeout(500)
                page.mouse.click(26, h - 15)
            t0, last, png = time.monotonic(), None, None
            while time.monotonic() - t0 < a.max_wait:
                page.wait_for_timeout(10_000)
                png = page.screenshot(timeout=120_000)
                img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))
                if last is not None and np.array_equal(img, last) and img.std() > 20:
                    break
                last = img
            browser.close()
        Image.open(io.BytesIO(png)).convert("RGB").save(a.out, optimize=True)
        print(f"{a.out}: after {time.monotonic() - t0:.0f} s")
    finally:
        proc.terminate()
        proc.wait(15)


if __name__ == "__main__":
    main()
