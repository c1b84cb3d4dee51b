"""A meshcat server bound to 127.0.0.1 only, in a subprocess.

meshcat 0.3.2 binds its ZMQ socket to 127.0.0.1 but its tornado web server to every interface
(``app.listen(port)`` without an address), which would expose the robot to the network. The
subprocess (``python -m pinbarrier.viz --serve``, see :func:`serve`) subclasses meshcat's bridge so
that the web server listens on the given host too.
"""

from __future__ import annotations

import os
import subprocess
import sys
from dataclasses import dataclass
from typing import Any

from ..errors import VizError

LOOPBACK = "127.0.0.1"


@dataclass
class MeshcatServer:
    """A meshcat ZMQ/web server process bound to one host; :meth:`close` stops it."""

    process: subprocess.Popen[bytes]
    zmq_url: str
    web_url: str

    @property
    def pid(self) -> int:
        return int(self.process.pid)

    def close(self) -> None:
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()

    def __enter__(self) -> MeshcatServer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def start_server(host: str = LOOPBACK, timeout: float = 20.0) -> MeshcatServer:
    """Start meshcat's server in a subprocess with both its ZMQ and its web socket bound to ``host``.

    The subprocess runs :func:`serve` (``python -m pinbarrier.viz --serve``), which subclasses meshcat's
    ``ZMQWebSocketBridge`` so that the tornado app listens on ``host`` instead of every interface.
    """
    import queue
    import threading

    proc = subprocess.Popen(
        [sys.executable, "-u", "-m", "pinbarrier.viz", "--serve", "--host", host],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        env=dict(os.environ),
        start_new_session=True,
    )
    lines: queue.Queue[str] = queue.Queue()

    def reader() -> None:  # a thread, so a silent server cannot block us past the timeout
        assert proc.stdout is not None
        for raw in proc.stdout:
            lines.put(raw.decode("utf-8", "replace").strip())

    threading.Thread(target=reader, daemon=True).start()
    urls: dict[str, str] = {}
    try:
        while len(urls) < 2:
            key, _, value = lines.get(timeout=timeout).partition("=")
            if value:
                urls[key] = value
    except queue.Empty:
        proc.kill()
        proc.wait()
        raise VizError(f"the meshcat server did not start within {timeout:g} s (exit code {proc.poll()})") from None
    return MeshcatServer(proc, urls["zmq_url"], urls["web_url"])


def listening_addresses(pid: int) -> list[tuple[str, int]]:
    """(address, port) of every TCP socket process ``pid`` listens on (psutil)."""
    import psutil

    conns = psutil.Process(pid).net_connections(kind="inet")
    return sorted({(c.laddr.ip, c.laddr.port) for c in conns if c.status == psutil.CONN_LISTEN})


def is_loopback(address: str) -> bool:
    """True for 127.0.0.0/8 and ::1; False for the wildcards 0.0.0.0 and :: and every other address."""
    import ipaddress

    return ipaddress.ip_address(address.split("%")[0]).is_loopback


def serve(host: str) -> None:
    """Run meshcat's ZMQ/web bridge with the web server bound to ``host`` (body of the server subprocess)."""
    from meshcat.servers.zmqserver import ZMQWebSocketBridge

    class LoopbackBridge(ZMQWebSocketBridge):  # type: ignore[misc]
        def make_app(self) -> Any:
            app = super().make_app()
            listen = app.listen

            def listen_on_host(port: int, **kwargs: Any) -> Any:
                # meshcat calls app.listen(port): tornado then binds 0.0.0.0 and ::
                return listen(port, address=host, **kwargs)

            app.listen = listen_on_host
            return app

    bridge = LoopbackBridge(host=host)
    print(f"zmq_url={bridge.zmq_url}", flush=True)
    print(f"web_url={bridge.web_url}", flush=True)
    try:
        bridge.run()
    except KeyboardInterrupt:
        pass


def main(argv: list[str] | None = None) -> None:
    """``python -m pinbarrier.viz --serve [--host H]``: the server subprocess of :func:`start_server`."""
    import argparse

    parser = argparse.ArgumentParser(description="meshcat server bound to one host (used by start_server)")
    parser.add_argument("--serve", action="store_true")
    parser.add_argument("--host", default=LOOPBACK)
    args = parser.parse_args(argv)
    if args.serve:
        serve(args.host)
