"""The meshcat-server subprocess of the live viewer and of page export, bound to 127.0.0.1.

MeshCat 0.3.2's ``meshcat-server`` reports ``http://127.0.0.1:7000`` but its tornado web server
listens on every interface (``0.0.0.0`` and ``::``) and has no option to change that. The server is
therefore started by a small launcher that binds tornado to 127.0.0.1 (ZeroMQ already is), and the
URLs it reports are checked. ``Visualizer.close()`` is broken, so the server is stopped by
terminating its process; the launcher also exits by itself if the Python process that started it dies.
"""

from __future__ import annotations

import contextlib
import io
import os
import selectors
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from urllib.parse import urlparse

LOCALHOST = "127.0.0.1"
_SERVER_START_TIMEOUT = 30.0
_ZMQ_TIMEOUT_MS = 120_000

# Runs meshcat-server with tornado bound to 127.0.0.1. meshcat's own main() calls app.listen(port)
# with no address, which listens on all interfaces. The watchdog stops the server when the process
# that started it is gone (killed without running atexit), so no server outlives its owner.
_LAUNCHER = r"""
import os, sys
import tornado.ioloop, tornado.web
_listen = tornado.web.Application.listen
def _listen_localhost(self, port, address=None, **kwargs):
    return _listen(self, port, "127.0.0.1", **kwargs)
tornado.web.Application.listen = _listen_localhost
_owner = int(sys.argv[1])
def _watchdog():
    if os.getppid() != _owner:
        os._exit(0)
tornado.ioloop.PeriodicCallback(_watchdog, 1000).start()
sys.argv = ["meshcat-server"]
from meshcat.servers.zmqserver import main
main()
"""


def _import_meshcat():
    # meshcat 0.3.2 imports zmq.eventloop.ioloop, deprecated since pyzmq 17: not the user's concern.
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        import meshcat
        import meshcat.animation
        import meshcat.geometry
        import meshcat.servers.zmqserver  # noqa: F401
    return meshcat


# ---------------------------------------------------------------------------------------- server
class _Server:
    """A meshcat-server subprocess bound to 127.0.0.1, and a MeshCat client connected to it."""

    def __init__(self):
        meshcat = _import_meshcat()
        import zmq
        from meshcat.visualizer import ViewerWindow

        self._stderr = tempfile.TemporaryFile()
        env = dict(os.environ)
        # The server must import the same meshcat as this process.
        meshcat_parent = str(Path(meshcat.__file__).resolve().parent.parent)
        env["PYTHONPATH"] = os.pathsep.join(p for p in (meshcat_parent, env.get("PYTHONPATH")) if p)
        # A session of its own: Ctrl-C on a notebook cell or a terminal must not kill the server
        # behind the viewer's back; it is stopped by close(), atexit or its watchdog instead.
        self.proc = subprocess.Popen(
            [sys.executable, "-u", "-c", _LAUNCHER, str(os.getpid())],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=self._stderr,
            env=env,
            start_new_session=True,
        )
        try:
            self.zmq_url, self.web_url = self._read_urls()
            for url in (self.zmq_url, self.web_url):
                if urlparse(url).hostname != LOCALHOST:
                    raise RuntimeError(f"meshcat-server reported {url!r}, which is not bound to {LOCALHOST}")
            with contextlib.redirect_stdout(io.StringIO()):  # ViewerWindow prints the URL
                window = ViewerWindow(zmq_url=self.zmq_url, start_server=False, server_args=[])
            # A hung server must not hang the caller forever.
            window.zmq_socket.setsockopt(zmq.RCVTIMEO, _ZMQ_TIMEOUT_MS)
            window.zmq_socket.setsockopt(zmq.LINGER, 0)
            window.server_proc = self.proc
            self.vis = meshcat.Visualizer(window=window)
        except BaseException:
            self.stop()
            raise

    @property
    def pid(self) -> int:
        return self.proc.pid

    def _read_urls(self) -> tuple[str, str]:
        # The server prints "zmq_url=..." then "web_url=..." once it listens.
        sel = selectors.DefaultSelector()
        sel.register(self.proc.stdout, selectors.EVENT_READ)
        buf = b""
        deadline = time.monotonic() + _SERVER_START_TIMEOUT
        try:
            while not _both_urls(buf):
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    raise RuntimeError(f"meshcat-server did not start within {_SERVER_START_TIMEOUT:.0f} s")
                if not sel.select(remaining):
                    continue
                chunk = os.read(self.proc.stdout.fileno(), 4096)
                if not chunk:
                    self.proc.wait(timeout=5)
                    self._stderr.seek(0)
                    err = self._stderr.read().decode("utf-8", "replace")[-2000:]
                    raise RuntimeError(f"meshcat-server exited with code {self.proc.returncode}:\n{err}")
                buf += chunk
        finally:
            sel.close()
        urls = {}
        for line in buf.decode("utf-8", "replace").splitlines():
            key, _, value = line.strip().partition("=")
            if key in ("zmq_url", "web_url"):
                urls[key] = value
        if len(urls) != 2:
            raise RuntimeError(f"unexpected meshcat-server output: {buf!r}")
        return urls["zmq_url"], urls["web_url"]

    def stop(self) -> None:
        """Terminate the server process (Visualizer.close() is broken in meshcat 0.3.2)."""
        vis = getattr(self, "vis", None)
        if vis is not None:
            with contextlib.suppress(Exception):
                vis.window.zmq_socket.close(linger=0)
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        for f in (self.proc.stdout, self._stderr):
            with contextlib.suppress(Exception):
                f.close()


def _both_urls(buf: bytes) -> bool:
    lines = buf.split(b"\n")[:-1]  # complete lines only
    return any(x.startswith(b"zmq_url=") for x in lines) and any(x.startswith(b"web_url=") for x in lines)
