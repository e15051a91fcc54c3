"""``afmscan view``: loopback-only sockets, a clean stop, and panels really drawn in a browser.

The browser test loads the page in headless Chromium (Debian package ``chromium``, driven
by playwright with SwiftShader for WebGL) and checks the screenshot: the image panels
show the viridis colours of the specimen, the time series their line colours and the
state timeline its lanes; a viewer that draws nothing (still loading, no data, a broken
blueprint) has none of them. It skips, saying why, where chromium or playwright is
missing, unless ``AFMSCAN_REQUIRE_BROWSER`` is set (``.ci/run`` installs both and sets it).
"""

import io
import os
import pathlib
import queue
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from click.testing import CliRunner

from afmscan.cli import main

CHROMIUM_ARGS = ["--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--ignore-gpu-blocklist",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync", "--no-first-run"]


def _chromium():
    for p in ("/usr/bin/chromium", shutil.which("chromium"), shutil.which("chromium-browser")):
        if p and os.path.isfile(p):
            return p
    return None


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("view")
    n = 64
    yy, xx = np.mgrid[0:n, 0:n]
    np.save(tmp / "holes.npy", -20e-9 * (((xx % 16) < 6) & ((yy % 16) < 6)))
    out = tmp / "run"
    r = CliRunner().invoke(main, ["image", str(tmp / "holes.npy"), "--size", "1um", "--fraction", "0.2",
                                  "--out", str(out), "--no-progress"])
    assert r.exit_code == 0, r.output
    return out


def _lines_until_url(proc, timeout_s=120):
    """stdout lines up to the viewer's URL line (printed once both ports accept connections)."""
    lines, q = [], queue.Queue()
    threading.Thread(target=lambda: [q.put(ln) for ln in iter(proc.stdout.readline, "")] + [q.put(None)],
                     daemon=True).start()
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            line = q.get(timeout=1)
        except queue.Empty:
            continue
        if line is None:
            break
        lines.append(line)
        if "http://" in line:
            return lines, line.split(": ", 1)[1].split()[0]
    os.killpg(proc.pid, signal.SIGKILL)
    raise AssertionError(f"no URL from afmscan within {timeout_s} s: {lines} {proc.stderr.read()}")


def _start_view(target, port, lines=None):
    cmd = [sys.executable, "-c", "from afmscan.cli import main; main()", "view", str(target), "--no-browser",
           "--port", str(port)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    printed, url = _lines_until_url(proc, 60)
    if lines is not None:
        lines += printed
    return proc, url


def _stop(proc):
    proc.send_signal(signal.SIGTERM)
    try:
        proc.wait(60)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        raise


_PRINTED = []          # what the module's server printed up to its URL


@pytest.fixture(scope="module")
def server(run_dir):
    port = _free_port()
    proc, url = _start_view(run_dir, port, _PRINTED)
    yield proc, url, port
    if proc.poll() is None:
        _stop(proc)


def _listening(pid):
    import psutil

    root = psutil.Process(pid)
    socks = []
    for p in [root, *root.children(recursive=True)]:
        socks += [(c.laddr.ip, c.laddr.port) for c in p.net_connections(kind="inet") if c.status == psutil.CONN_LISTEN]
    return socks


def test_view_listens_on_loopback_only(server):
    proc, url, port = server
    socks = _listening(proc.pid)
    ports = {p for _, p in socks}
    assert port in ports and len(ports) == 2, socks          # the page and the gRPC server, nothing else
    assert all(ip in ("127.0.0.1", "::1") for ip, _ in socks), socks
    assert url.startswith(f"http://127.0.0.1:{port}/") and "127.0.0.1%3A" in url


def test_view_says_the_viewer_may_be_slow_to_load(server):
    from afmscan.viz.rerun_server import SLOW_LOAD_NOTE

    notes = [ln for ln in _PRINTED if "minute" in ln]
    assert [ln.strip() for ln in notes] == [SLOW_LOAD_NOTE] and "software rendering" in SLOW_LOAD_NOTE


def test_view_stops_cleanly_on_sigterm_and_ctrl_c(run_dir):
    for sig in (signal.SIGTERM, signal.SIGINT):
        proc, _ = _start_view(run_dir, _free_port())
        import psutil

        children = [c.pid for c in psutil.Process(proc.pid).children(recursive=True)]
        assert children, "no server process"
        proc.send_signal(sig)
        assert proc.wait(60) == 0                    # the server is stopped within 10 s; a loaded machine is slow
        assert "stopped the viewer" in proc.stderr.read()
        for pid in children:                                   # the rerun server is gone too
            assert not pathlib.Path(f"/proc/{pid}").exists() or _zombie(pid), pid


def test_image_view_serves_after_the_run(tmp_path, run_dir):
    spec = run_dir.parent / "holes.npy"
    port = _free_port()
    cmd = [sys.executable, "-c", "from afmscan.cli import main; main()", "image", str(spec), "--size", "1um",
           "--fraction", "0.2", "--out", str(tmp_path / "run"), "--no-progress", "--no-raster", "--view",
           "--view-port", str(port), "--no-browser"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        lines, url = _lines_until_url(proc)                           # the run's summary, then the viewer's URL
        assert "PSNR" in "".join(lines) and url.startswith(f"http://127.0.0.1:{port}/"), lines
        assert (tmp_path / "run" / "run.rrd").is_file()              # the run's files are complete first
        socks = _listening(proc.pid)
        assert port in {p for _, p in socks} and all(ip == "127.0.0.1" for ip, _ in socks), socks
    finally:
        _stop(proc)
    assert proc.returncode == 0


def _zombie(pid):
    try:
        return pathlib.Path(f"/proc/{pid}/stat").read_text().split()[2] == "Z"
    except OSError:
        return True


def test_view_bad_input(tmp_path, run_dir):
    r = CliRunner().invoke(main, ["view", str(tmp_path / "nothing")])
    assert r.exit_code == 2 and "no such run folder" in r.output
    (tmp_path / "empty").mkdir()
    r = CliRunner().invoke(main, ["view", str(tmp_path / "empty")])
    assert r.exit_code == 2 and "no run.rrd" in r.output
    (tmp_path / "x.rrd").write_text("not a recording")
    r = CliRunner().invoke(main, ["view", str(tmp_path / "x.rrd")])
    assert r.exit_code == 2 and "not a Rerun recording" in r.output
    with socket.socket() as s:                                  # a port that is taken
        s.bind(("127.0.0.1", 0))
        s.listen()
        r = CliRunner().invoke(main, ["view", str(run_dir), "--port", str(s.getsockname()[1]), "--no-browser"])
    assert r.exit_code == 2 and "in use" in r.output
    r = CliRunner().invoke(main, ["view", str(run_dir), "--port", "70000"])
    assert r.exit_code == 2 and "--port" in r.output and "65535" in r.output
    r = CliRunner().invoke(main, ["image", str(tmp_path / "x.npy"), "--view", "--no-rrd"])
    assert r.exit_code == 2 and "--no-rrd" in r.output


@pytest.mark.parametrize("port", ["99999", "65536", "-1", "1e3"])
def test_out_of_range_ports_are_refused_up_front(tmp_path, port):
    t0 = time.monotonic()
    r = CliRunner().invoke(main, ["view", str(tmp_path / "nothing"), "--port", port, "--no-browser"])
    assert r.exit_code == 2 and "'--port'" in r.output and len(r.output.strip().splitlines()) == 1, r.output
    spec = tmp_path / "z.npy"
    np.save(spec, np.zeros((16, 16)))
    r = CliRunner().invoke(main, ["image", str(spec), "--size", "1um", "--out", str(tmp_path / "o"), "--view",
                                  "--view-port", port, "--no-browser"])
    assert r.exit_code == 2 and "'--view-port'" in r.output and len(r.output.strip().splitlines()) == 1, r.output
    assert not (tmp_path / "o").exists() and time.monotonic() - t0 < 5       # before any work, no time-out


def test_view_port_without_view_is_refused(tmp_path):
    spec = tmp_path / "z.npy"
    np.save(spec, np.zeros((16, 16)))
    r = CliRunner().invoke(main, ["image", str(spec), "--size", "1um", "--out", str(tmp_path / "o"),
                                  "--view-port", "9999"])
    assert r.exit_code == 2 and "--view-port applies with --view" in r.output
    assert not (tmp_path / "o").exists()


def test_port_zero_means_any_free_port():
    from afmscan._shared.errors import InputError
    from afmscan.viz.rerun_server import check_port

    ports = {check_port(0) for _ in range(3)}
    assert all(1024 <= p <= 65535 for p in ports)
    with pytest.raises(InputError, match="0 for any free one"):
        check_port(65536)


# colours the recording draws (afmscan.viz.rerun_recording / rerun_blueprint) and viridis' ends
VIRIDIS_TOP, VIRIDIS_BOTTOM = (253, 231, 37), (68, 1, 84)
POSITION_BLUE, ERROR_ORANGE, SCAN_GREEN = (80, 160, 255), (255, 150, 60), (60, 200, 90)


def _count(img, rgb, tol=40):
    return int((np.abs(img[..., :3].astype(int) - np.array(rgb)).max(axis=-1) <= tol).sum())


def _panels_drawn(img):
    """Counts of each expected colour in the half of the page where it belongs (below the top bar)."""
    w = img.shape[1]
    img = img[40:]
    left, right = img[:, : w // 2], img[:, w // 2:]
    return {"viridis top (images)": _count(left, VIRIDIS_TOP), "viridis bottom (images)": _count(left, VIRIDIS_BOTTOM),
            "position (series)": _count(right, POSITION_BLUE), "error (series)": _count(right, ERROR_ORANGE),
            "scan state (timeline)": _count(right, SCAN_GREEN)}


def _skip_or_fail(reason):
    if os.environ.get("AFMSCAN_REQUIRE_BROWSER"):          # set by .ci/run: CI must really run it
        pytest.fail(reason + " and AFMSCAN_REQUIRE_BROWSER is set")
    pytest.skip(reason)


def _fields(buf):
    """A protobuf message's fields: number -> list of values (ints for varints, bytes for the rest)."""
    out, i = {}, 0

    def varint(i):
        v = shift = 0
        while True:
            c = buf[i]
            i += 1
            v |= (c & 0x7F) << shift
            shift += 7
            if c < 0x80:
                return v, i

    while i < len(buf):
        key, i = varint(i)
        kind = key & 7
        if kind == 0:
            v, i = varint(i)
        elif kind == 2:
            n, i = varint(i)
            v, i = bytes(buf[i:i + n]), i + n
        elif kind in (1, 5):
            n = 8 if kind == 1 else 4
            v, i = int.from_bytes(buf[i:i + n], "little"), i + n
        else:
            raise ValueError(f"protobuf wire type {kind}")
        out.setdefault(key >> 3, []).append(v)
    return out


def _time_cursor(state_bytes):
    """(timeline, cursor s, end s) of the first recording in the viewer's ``GetStateResponse``, or None.

    The fields as rerun.experimental.ViewerClient reads them (recordings = 3; a recording's
    timelines = 2 with its range = 3, start = 1, end = 2; its current_time = 3 with timeline = 1,
    time = 3; times in ns, a field left out is 0).
    """
    recs = _fields(state_bytes).get(3, [])
    if not recs:
        return None
    rec = _fields(recs[0])
    if 3 not in rec or 2 not in rec:
        return None
    cur = _fields(rec[3][0])
    name = _fields(cur[1][0])[1][0].decode()
    t = _fields(cur[3][0]).get(1, [0])[0] if 3 in cur else None
    for tl in rec[2]:
        tl = _fields(tl)
        if _fields(tl[1][0])[1][0].decode() == name and 3 in tl:
            rng = _fields(tl[3][0])
            end = rng.get(2, [0])[0]
            return (name, None if t is None else t / 1e9, end / 1e9) if end > 0 else None
    return None


def test_time_cursor_decodes_the_viewer_state():
    def field(n, payload):
        return bytes([n << 3 | 2, len(payload)]) + payload

    def num(n, v):
        out = bytes([n << 3])
        while True:
            out += bytes([(v & 0x7F) | (0x80 if v > 0x7F else 0)])
            v >>= 7
            if not v:
                return out

    tl = field(1, field(1, b"sim_time"))
    rec = field(1, b"rec") + field(2, tl + num(2, 2) + field(3, num(2, 7_451_160_000))) + field(
        3, tl + num(2, 2) + field(3, num(1, 700_000_007)))
    assert _time_cursor(field(3, rec)) == ("sim_time", 0.700000007, 7.45116)
    assert _time_cursor(field(1, b"catalog")) is None                       # nothing loaded yet


def test_view_draws_the_panels_in_a_browser_and_plays_from_the_start(server, tmp_path):
    """The panels are drawn (colours), the titles fit a 1600 px window, and the run plays from t = 0.

    The time cursor is read from the viewer itself (its state, as the Viewer Control API gives
    it) about every second from the moment the page loads: the first cursor is near the
    start of the run (a viewer "following" the data opens at its end), and a later one is
    further on (it plays). Then the replay is paused and the colours are counted.
    """
    chromium = _chromium()
    if chromium is None:
        _skip_or_fail("chromium is not installed (apt-get install -y chromium; .ci/run does it)")
    try:
        from playwright import sync_api
    except ImportError:
        _skip_or_fail("playwright is not installed (pip install -e '.[test]')")
    from PIL import Image

    proc, url, _ = server
    need = {"viridis top (images)": 5000, "viridis bottom (images)": 5000, "position (series)": 300,
            "error (series)": 300, "scan state (timeline)": 500}
    state_js = "() => { try { return window._handle ? Array.from(window._handle.viewer_state()) : null } " \
               "catch (e) { return null } }"
    shot, cursors = tmp_path / "viewer.png", []
    with sync_api.sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=chromium, args=CHROMIUM_ARGS)
        try:
            page = browser.new_page(viewport={"width": 1600, "height": 900})
            page.goto(url)
            blank = np.asarray(Image.open(io.BytesIO(page.screenshot(timeout=60_000))).convert("RGB"))
            # 1. the time cursor, about every second, until it has moved (the viewer loads in about
            # 60-100 s on a busy 2-core machine; the long deadline is for a loaded one)
            t0 = time.monotonic()
            while time.monotonic() - t0 < 240:
                page.wait_for_timeout(1000)
                state = page.evaluate(state_js)
                c = _time_cursor(state) if state else None
                if c and c[1] is not None:
                    cursors.append((time.monotonic() - t0, *c))
                    if cursors[-1][0] - cursors[0][0] > 5 and cursors[-1][2] != cursors[0][2]:
                        break
            print(f"time cursor (wall s, timeline, cursor s, end s): first {cursors[:1]}, last {cursors[-1:]}")
            # 2. pause (the play button, lower left) and let the panels settle: at the software
            # renderer's frame or two a second the time series' bounds lag behind a playing cursor
            page.mouse.click(26, 900 - 15)
            t1, counts = time.monotonic(), {}
            while time.monotonic() - t1 < 150:
                page.wait_for_timeout(5000)
                page.screenshot(path=str(shot), timeout=60_000)
                counts = _panels_drawn(np.asarray(Image.open(shot).convert("RGB")))
                print(f"viewer {time.monotonic() - t1:.0f} s after the pause: {counts}")
                if all(counts[k] >= v for k, v in need.items()):
                    break
        finally:
            browser.close()
    assert all(counts[k] >= v for k, v in need.items()), (counts, need, str(shot))
    before = _panels_drawn(blank)                                # the page before the viewer drew anything
    assert not all(before[k] >= v for k, v in need.items()), before
    assert cursors, "the viewer never reported a time cursor"
    (_, timeline, first, end), last = cursors[0], cursors[-1]
    assert timeline == "sim_time" and end > 1.0, cursors[0]
    assert first < 0.4 * end, cursors[:3]                        # opened at the start, not at the end
    assert last[2] != first and (last[2] > first or last[2] < 0.4 * end), cursors   # it plays (and loops)
