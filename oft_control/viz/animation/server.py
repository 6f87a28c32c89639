"""The live meshcat server on 127.0.0.1: a child process that never outlives its parent."""

from __future__ import annotations

import atexit
import contextlib
import io
import logging
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import IO

from ...errors import ConfigError, ViewerError
from ...results.sim_result import SimResult
from .options import LOOPBACK, AnimationOptions

log = logging.getLogger(__name__)


# --- live server ----------------------------------------------------------------------------

class MeshcatServer:
    """meshcat's ZMQ/web bridge in a child process on 127.0.0.1; use as a context manager.

    `port` is the web port (None: the first free one from 7000). A `port` that is in use
    raises `ConfigError`. The child is terminated on `close()`, at interpreter exit, on SIGTERM
    to this process (while running), and exits by itself if this process dies.
    """

    def __init__(self, port: int | None = None, startup_timeout_s: float = 30.0) -> None:
        if port is not None and not (0 < int(port) < 65536):
            raise ConfigError(f"port {port!r} is invalid; use 1–65535 or omit it")
        self.port = port
        self.startup_timeout_s = startup_timeout_s
        self.proc: subprocess.Popen | None = None
        self.zmq_url = ""
        self.web_url = ""
        self._log: IO[bytes] | None = None

    def start(self) -> "MeshcatServer":
        """Start the child and wait until it reports its URLs."""
        args = [sys.executable, "-u", "-m", "oft_control.viz.animation.server", "--serve",
                "--parent-pid", str(os.getpid())]
        if self.port is not None:
            args += ["--port", str(int(self.port))]
        env = dict(os.environ)
        root = str(Path(__file__).resolve().parents[3])
        env["PYTHONPATH"] = root + os.pathsep + env.get("PYTHONPATH", "")
        self._log = tempfile.TemporaryFile()
        self.proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=self._log,
                                     stdin=subprocess.DEVNULL, env=env)
        _LIVE.add(self)
        lines: list[str] = []
        reader = threading.Thread(target=self._read_urls, args=(lines,), daemon=True)
        reader.start()
        reader.join(self.startup_timeout_s)
        if len(lines) < 2:
            code = self.proc.poll()
            err = self._stderr()
            self.close()
            if "PORT_IN_USE" in err:
                raise ConfigError(f"port {self.port} on {LOOPBACK} is in use; choose another "
                                  f"--port or omit --port to take the next free one")
            raise ViewerError(f"the meshcat server did not start (exit code {code}): "
                              f"{err.strip()[-800:] or 'no output'}")
        self.zmq_url, self.web_url = lines[0], lines[1]
        return self

    def _read_urls(self, lines: list[str]) -> None:
        assert self.proc is not None and self.proc.stdout is not None
        for raw in self.proc.stdout:
            text = raw.decode("utf-8", "replace").strip()
            for key in ("zmq_url=", "web_url="):
                if text.startswith(key):
                    lines.append(text[len(key):])
            if len(lines) >= 2:
                return

    def _stderr(self) -> str:
        if self._log is None:
            return ""
        self._log.seek(0)
        return self._log.read().decode("utf-8", "replace")

    def alive(self) -> bool:
        """True while the child runs."""
        return self.proc is not None and self.proc.poll() is None

    def close(self) -> None:
        """Terminate the child (SIGTERM, then SIGKILL after 3 s) and wait for it."""
        proc, self.proc = self.proc, None
        _LIVE.discard(self)
        if proc is not None:
            if proc.poll() is None:
                proc.terminate()
                try:
                    proc.wait(3.0)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()
            if proc.stdout is not None:
                proc.stdout.close()
        if self._log is not None:
            self._log.close()
            self._log = None

    def __enter__(self) -> "MeshcatServer":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()


_LIVE: set[MeshcatServer] = set()


@atexit.register
def _close_live_servers() -> None:
    for server in list(_LIVE):
        server.close()


def connect(server: MeshcatServer, timeout_s: float = 20.0):
    """A `meshcat.Visualizer` talking to `server`; a dead server raises instead of hanging."""
    import meshcat
    import zmq

    with contextlib.redirect_stdout(io.StringIO()):   # meshcat prints the URL itself
        vis = meshcat.Visualizer(zmq_url=server.zmq_url)
    for sock in (vis.window.zmq_socket,):
        sock.setsockopt(zmq.RCVTIMEO, int(timeout_s * 1000))
        sock.setsockopt(zmq.LINGER, 0)
    return vis


@contextlib.contextmanager
def live_viewer(port: int | None = None):
    """``with live_viewer() as (server, vis)``: a loopback meshcat server and a visualizer
    connected to it. Ctrl-C, SIGTERM and SIGHUP raise KeyboardInterrupt inside the block (so
    a shell that started us ignoring SIGINT still stops us), and the server is stopped on
    every way out (normal exit, Ctrl-C, a signal, an exception)."""
    stop_signals = [s for s in (signal.SIGINT, signal.SIGTERM, getattr(signal, "SIGHUP", None))
                    if s is not None]
    in_main = threading.current_thread() is threading.main_thread()
    previous = {s: signal.getsignal(s) for s in stop_signals} if in_main else {}
    for s in previous:
        signal.signal(s, _raise_keyboard_interrupt)
    server = MeshcatServer(port)
    try:
        server.start()
        yield server, connect(server)
    finally:
        server.close()
        for s, handler in previous.items():
            signal.signal(s, handler)


def serve_until(server: MeshcatServer, serve_for_s: float | None) -> None:
    """Keep `server` serving for `serve_for_s` seconds (None: until KeyboardInterrupt)."""
    start = time.monotonic()
    while serve_for_s is None or time.monotonic() - start < serve_for_s:
        if not server.alive():
            raise ViewerError("the meshcat server exited unexpectedly")
        time.sleep(0.1)


def draw_scene(vis, results, robots, options, labels=None):
    """`build_scene` on a live visualizer; a server that stops answering is a `ViewerError`."""
    import zmq

    from .scene import build_scene

    try:
        return build_scene(vis, results, robots, options, labels)
    except zmq.error.Again:
        raise ViewerError("the meshcat server stopped answering while the scene was "
                          "sent") from None


BATCH = b"oft_batch"
"""A ZMQ request of oft's server carrying several meshcat commands (one round trip)."""


def send_batch(vis, commands, wait: bool = True) -> None:
    """Send meshcat `commands` (``meshcat.commands.SetTransform``, …) to oft's live server in
    one request: the server applies them in order, as if sent one by one (its scene tree,
    the open pages), and answers once. A live view of a Panda sends 25 transforms per update:
    one round trip instead of 25. With ``wait=False`` the answer is left to `collect_answer`
    (call it before anything else is sent), so the caller does not wait for the server."""
    import umsgpack

    frames = [BATCH]
    for command in commands:
        data = command.lower()
        frames += [data["type"].encode("utf-8"), data["path"].encode("utf-8"),
                   umsgpack.packb(data)]
    vis.window.zmq_socket.send_multipart(frames)
    if wait:
        vis.window.zmq_socket.recv()


def collect_answer(vis) -> None:
    """Receive the answer to a `send_batch(..., wait=False)`."""
    vis.window.zmq_socket.recv()


class _Mute:
    """Stands in for the bridge's ZMQ socket while a batch is applied (one answer at the end)."""

    def send(self, data) -> None:
        pass


def serve_live(result: SimResult | list[SimResult], robot=None,
               port: int | None = None, serve_for_s: float | None = None,
               options: AnimationOptions = AnimationOptions(), on_ready=None,
               labels: list[str] | None = None):
    """Serve the animation of `result` (one run, or several on one clock) on
    http://127.0.0.1:PORT/static/ until Ctrl-C.

    `on_ready(url, summary)` is called once the scene is on the server (the CLI prints the
    URL). Returns the `SceneSummary` after `serve_for_s` seconds if given. The server process
    is stopped on every way out (normal return, Ctrl-C, SIGTERM, an exception).
    """
    from .frames import resolve_robots

    results = list(result) if isinstance(result, (list, tuple)) else [result]
    robots = resolve_robots(results, robot)
    with live_viewer(port) as (server, vis):
        summary = draw_scene(vis, results, robots, options, labels)
        if on_ready is not None:
            on_ready(server.web_url, summary)
        serve_until(server, serve_for_s)
        return summary


def _raise_keyboard_interrupt(signum, frame) -> None:
    raise KeyboardInterrupt(f"signal {signum}")


# --- the child process ----------------------------------------------------------------------

def _server_main(argv: list[str]) -> int:
    """Child entry point: meshcat's bridge on 127.0.0.1 that dies with its parent."""
    import argparse

    parser = argparse.ArgumentParser(prog="python -m oft_control.viz.animation.server --serve")
    parser.add_argument("--serve", action="store_true", required=True)
    parser.add_argument("--port", type=int, default=None)
    parser.add_argument("--parent-pid", type=int, required=True)
    args = parser.parse_args(argv)

    _die_with_parent(args.parent_pid)
    import tornado.ioloop
    import tornado.web
    from meshcat.servers.zmqserver import ZMQWebSocketBridge

    from .page import live_page

    html = live_page()

    class OftPage(tornado.web.RequestHandler):
        """oft's page (legend, labels, orbit target) instead of meshcat's index.html."""

        def get(self) -> None:
            self.set_header("Cache-Control", "no-store")
            self.write(html)

    class LoopbackBridge(ZMQWebSocketBridge):
        """meshcat's bridge with the web server bound to 127.0.0.1 (0.3.2 binds all)."""

        def make_app(self):
            app = super().make_app()
            app.add_handlers(r".*", [(r"/static/(?:index\.html)?", OftPage)])   # tried first
            listen = app.listen

            def listen_loopback(port, **kwargs):
                kwargs["address"] = LOOPBACK
                return listen(port, **kwargs)

            app.listen = listen_loopback
            return app

        def handle_zmq(self, frames):
            if frames[0] != BATCH:
                return super().handle_zmq(frames)
            socket, self.zmq_socket = self.zmq_socket, _Mute()
            try:
                for i in range(1, len(frames) - 2, 3):
                    super().handle_zmq(frames[i:i + 3])
            finally:
                self.zmq_socket = socket
            socket.send(b"ok")

    try:
        with contextlib.redirect_stdout(sys.stderr):   # meshcat's "port in use" chatter
            bridge = LoopbackBridge(host=LOOPBACK, port=args.port)
    except OSError as exc:
        print(f"PORT_IN_USE {args.port}: {exc}", file=sys.stderr)
        return 3
    print(f"zmq_url={bridge.zmq_url}", flush=True)
    print(f"web_url={bridge.web_url}", flush=True)
    sys.stdout = sys.stderr   # nothing more on the pipe the parent stopped reading

    def check_parent() -> None:
        if os.getppid() != args.parent_pid:
            bridge.ioloop.stop()

    tornado.ioloop.PeriodicCallback(check_parent, 500).start()
    try:
        bridge.run()
    except KeyboardInterrupt:
        pass
    return 0


def _die_with_parent(parent_pid: int) -> None:
    """Ask Linux to send us SIGTERM when the parent dies; exit now if it already has."""
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            PR_SET_PDEATHSIG = 1
            libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
        except (OSError, AttributeError):
            pass
    if os.getppid() != parent_pid:
        sys.exit(0)


if __name__ == "__main__":
    sys.exit(_server_main(sys.argv[1:]))
