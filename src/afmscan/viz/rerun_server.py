"""Serve a recording to the Rerun web viewer, on this machine only (127.0.0.1).

:class:`RerunWebServer` runs the ``rerun`` binary that ships with rerun-sdk as
``rerun --serve-web --bind 127.0.0.1 --web-viewer-port W --port G FILE.rrd``: an HTTP
server for the viewer's page (port W) and a gRPC server holding the recording (port G),
both bound to the loopback interface. The SDK's own ``rr.serve_grpc`` /
``rr.serve_web_viewer`` have no bind address and listen on 0.0.0.0 (checked with
rerun-sdk 0.41), which would expose the run to the network; that is why the binary is
run instead. The binary is started directly, not through the ``rerun`` Python entry
point, so stopping it stops the server (the entry point is a wrapper process that would
leave the server running); on Linux it is also told to exit if afmscan dies.

:func:`view_recording` is ``afmscan view``: start, print the URL, open the browser, serve
until Ctrl-C or SIGTERM, stop.
"""

from __future__ import annotations

import ctypes
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from urllib.parse import quote

import rerun_cli

from .._shared.errors import InputError

__all__ = ["RerunWebServer", "view_recording", "find_recording", "check_port", "DEFAULT_WEB_PORT", "MAX_PORT",
           "HOST", "SLOW_LOAD_NOTE"]

HOST = "127.0.0.1"
#: the web viewer's port unless one is given (Rerun's own default); a free one if it is taken
DEFAULT_WEB_PORT = 9090
#: The largest TCP port number.
MAX_PORT = 65535
#: Printed before the URL: the page is slow to appear where the browser renders without a GPU.
SLOW_LOAD_NOTE = ("afmscan: the viewer may take a minute or two to load in a browser that renders without a GPU "
                  "(software rendering); it then plays the run from its start")


def find_recording(path):
    """The ``.rrd`` to show: ``path`` itself, or ``path/run.rrd`` for a run folder.

    Raises
    ------
    InputError
        Neither exists, or the file does not look like a Rerun recording.
    """
    p = os.fspath(path)
    if os.path.isdir(p):
        rrd = os.path.join(p, "run.rrd")
        if not os.path.isfile(rrd):
            raise InputError(f"{p}: no run.rrd in this folder (was it written with --no-rrd?)")
        p = rrd
    elif not os.path.isfile(p):
        raise InputError(f"{p}: no such run folder or .rrd file")
    with open(p, "rb") as fh:
        magic = fh.read(4)
    if magic not in (b"RRF2", b"RRF1", b"RRF0"):
        raise InputError(f"{p}: not a Rerun recording (.rrd)")
    return os.path.abspath(p)


def _port_free(port):
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        try:
            s.bind((HOST, port))
        except OSError:
            return False
    return True


def _free_port():
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((HOST, 0))
        return s.getsockname()[1]


def check_port(port, name="--port"):
    """The web viewer's port: ``port`` if it is free on 127.0.0.1, else an error.

    ``None`` means :data:`DEFAULT_WEB_PORT`, or a free port if that one is taken; ``0`` means
    any free port.

    Raises
    ------
    InputError
        Not an integer in 0..65535, or already in use.
    """
    if port is None:
        return DEFAULT_WEB_PORT if _port_free(DEFAULT_WEB_PORT) else _free_port()
    if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= MAX_PORT:
        raise InputError(f"{name} must be a port number in 1..{MAX_PORT} (or 0 for any free one), got {port!r}")
    if port == 0:
        return _free_port()
    if not _port_free(port):
        raise InputError(f"{name} {port}: that port is in use on {HOST}; choose another")
    return port


def _rerun_binary():
    exe = os.path.join(os.path.dirname(rerun_cli.__file__), "rerun" + (".exe" if sys.platform == "win32" else ""))
    if os.environ.get("RERUN_CLI_PATH"):
        exe = os.environ["RERUN_CLI_PATH"]
    if not os.path.isfile(exe):
        raise OSError(f"the Rerun viewer binary is missing ({exe}); reinstall rerun-sdk")
    return exe


def _die_with_parent():
    """In the child: exit when the parent dies (Linux), so no server outlives afmscan."""
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)   # PR_SET_PDEATHSIG
    except Exception:                       # not Linux or no libc: Ctrl-C still stops it
        pass


class RerunWebServer:
    """The Rerun web viewer and one recording, served on 127.0.0.1 only.

    Parameters
    ----------
    rrd_path : str
        The recording (see :func:`find_recording`).
    web_port : int, optional
        Port of the viewer's page (see :func:`check_port`).
    grpc_port : int, optional
        Port of the gRPC server (default: a free one).
    startup_timeout_s : float
        How long to wait for both ports to accept connections.

    Use as a context manager, or call :meth:`start` and :meth:`stop`.
    """

    def __init__(self, rrd_path, web_port=None, grpc_port=None, startup_timeout_s=30.0):
        self.rrd_path = find_recording(rrd_path)
        self.web_port = check_port(web_port)
        self.grpc_port = check_port(grpc_port, "grpc_port") if grpc_port is not None else _free_port()
        if self.grpc_port == self.web_port:
            raise InputError("the web viewer and the gRPC server need different ports")
        self.startup_timeout_s = float(startup_timeout_s)
        self.process = None
        self._log = None

    @property
    def url(self):
        """The page to open: the viewer, told where the recording is."""
        source = f"rerun+http://{HOST}:{self.grpc_port}/proxy"
        return f"http://{HOST}:{self.web_port}/?url={quote(source, safe='')}"

    @property
    def pid(self):
        return None if self.process is None else self.process.pid

    def start(self):
        """Start the server; return the URL once both ports accept connections."""
        cmd = [_rerun_binary(), "--serve-web", "--bind", HOST, "--web-viewer-port", str(self.web_port),
               "--port", str(self.grpc_port), "--hide-welcome-screen", self.rrd_path]
        self._log = tempfile.TemporaryFile()
        env = {**os.environ, "RERUN_ANALYTICS": "false"}
        self.process = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=self._log, stderr=subprocess.STDOUT,
                                        env=env, preexec_fn=_die_with_parent if sys.platform.startswith("linux")
                                        else None)
        deadline = time.monotonic() + self.startup_timeout_s
        waiting = {self.web_port, self.grpc_port}
        while waiting:
            if self.process.poll() is not None:
                msg = self._log_tail()
                self.stop()
                raise OSError(f"the Rerun server exited at start ({msg})")
            for port in list(waiting):
                with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
                    s.settimeout(0.2)
                    if s.connect_ex((HOST, port)) == 0:
                        waiting.discard(port)
            if waiting and time.monotonic() > deadline:
                self.stop()
                raise OSError(f"the Rerun server did not open ports {sorted(waiting)} within "
                              f"{self.startup_timeout_s:g} s")
            if waiting:
                time.sleep(0.1)
        return self.url

    def _log_tail(self):
        if self._log is None:
            return "no output"
        self._log.seek(0)
        lines = [ln for ln in self._log.read().decode("utf-8", "replace").splitlines() if ln.strip()]
        return lines[-1].strip() if lines else "no output"

    def running(self):
        return self.process is not None and self.process.poll() is None

    def wait(self, poll_s=0.2):
        """Block until the server exits (Ctrl-C / SIGTERM reach the caller as usual)."""
        while self.running():
            time.sleep(poll_s)

    def stop(self, timeout_s=5.0):
        """Stop the server (SIGTERM, then SIGKILL after ``timeout_s``); safe to call twice."""
        p = self.process
        if p is not None and p.poll() is None:
            p.terminate()
            try:
                p.wait(timeout_s)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout_s)
        if self._log is not None:
            self._log.close()
            self._log = None

    def __enter__(self):
        self.start()
        return self

    def __exit__(self, *exc):
        self.stop()
        return False


def view_recording(path, port=None, open_browser=True, announce=print):
    """Serve a run's recording to the web viewer until Ctrl-C or SIGTERM (``afmscan view``).

    Parameters
    ----------
    path : str
        A run folder (its ``run.rrd``) or an ``.rrd`` file.
    port : int, optional
        The viewer's port (see :func:`check_port`).
    open_browser : bool
        Open the page in the default browser.
    announce : callable
        Called with :data:`SLOW_LOAD_NOTE`, then with the line that gives the URL.

    Raises
    ------
    InputError
        No recording at ``path``, or the port is taken.
    OSError
        The server could not start, or stopped by itself. Ctrl-C (KeyboardInterrupt) and
        the CLI's SIGTERM exception propagate after the server is stopped.
    """
    server = RerunWebServer(path, web_port=port)
    try:
        url = server.start()
        announce(SLOW_LOAD_NOTE)
        announce(f"Rerun viewer for {server.rrd_path}: {url}  (on {HOST} only; Ctrl-C stops it)")
        if open_browser:
            import webbrowser  # ~20 ms, and only --view without --no-browser opens one

            webbrowser.open(url)
        server.wait()
        raise OSError(f"the Rerun server stopped by itself (status {server.process.returncode}: "
                      f"{server._log_tail()})")
    finally:
        server.stop()
