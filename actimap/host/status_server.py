"""The agent's read-only HTTP status and map endpoint.

``GET /status`` returns the live status as JSON; ``GET /semantic.json``, ``/map.yaml``,
``/map.pgm`` and ``/semantic.png`` return the latest output files.  Nothing can be written:
every other method is answered 405.  The server binds to loopback unless the caller passes
``allow_remote=True`` (the CLI does so only for an explicit ``--bind``), so starting an agent
never exposes it to the network by accident.

A client cannot tie the agent up: a connection that sends nothing for ``IDLE_TIMEOUT_S`` is
closed, and one that trickles (a byte every few seconds, each within the idle timeout) is
closed ``REQUEST_DEADLINE_S`` after it was accepted, whatever it has sent or read by then;
at most ``MAX_CONNECTIONS`` are served at once (one thread each) and the next one is
answered 503 and closed at once, and a client that hangs up early is simply forgotten (no
traceback: a dropped connection is the client's business, not an agent failure).
"""

import io
import ipaddress
import json
import os
import socket
import sys
import threading
import time
from collections.abc import Callable
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any, Literal

from actimap.host.errors import InputError

FILES = {
    "/semantic.json": "application/json",
    "/map.yaml": "text/yaml",
    "/map.pgm": "image/x-portable-graymap",
    "/semantic.png": "image/png",
}

#: Seconds a connection may stay silent (no request byte, or a reply not read) before it
#: is closed; a status GET from loopback takes milliseconds.
IDLE_TIMEOUT_S = 5.0
#: Seconds a connection may last in all, request and reply: a client that keeps the idle
#: timeout at bay by trickling bytes still lets go of its slot.  A loopback GET takes
#: milliseconds; the largest file (semantic.png, a few hundred KB) crosses a slow Wi-Fi
#: link in a second or two.
REQUEST_DEADLINE_S = 15.0
#: Connections served at once; one thread each, so the cap bounds the agent's threads.
MAX_CONNECTIONS = 16

_BUSY = (
    b"HTTP/1.0 503 Service Unavailable\r\nContent-Type: application/json\r\n"
    b"Retry-After: 1\r\nConnection: close\r\nContent-Length: 48\r\n\r\n"
    b'{"error": "too many connections; retry shortly"}'
)


def _is_loopback(host):
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


class _DeadlineIO(socket.SocketIO):
    """A connection's socket as a raw file whose every read and write waits at most the
    idle timeout and never past the connection's deadline (then TimeoutError)."""

    def __init__(self, sock: socket.socket, mode: Literal["rb", "wb"], deadline: float) -> None:
        super().__init__(sock, mode)
        self._socket = sock
        self._deadline = deadline

    def _arm(self) -> None:
        remaining_s = self._deadline - time.monotonic()
        if remaining_s <= 0:
            raise TimeoutError("the connection's deadline has passed")
        self._socket.settimeout(min(IDLE_TIMEOUT_S, remaining_s))

    def readinto(self, buffer) -> int | None:
        self._arm()
        return super().readinto(buffer)

    def write(self, data) -> int | None:
        self._arm()
        return super().write(data)


class _CappedServer(ThreadingHTTPServer):
    """A threading HTTP server with a bound on concurrent connections, quiet about clients
    that hang up or time out."""

    daemon_threads = True
    #: the listen backlog: room for a burst of clients beyond the cap to get their 503
    #: rather than wait in SYN retries
    request_queue_size = 4 * MAX_CONNECTIONS

    def __init__(self, address, handler) -> None:
        super().__init__(address, handler)
        self._slots = threading.BoundedSemaphore(MAX_CONNECTIONS)

    def process_request(self, request, client_address):
        if not self._slots.acquire(blocking=False):
            # refused on the accepting thread: a short reply that fits any socket buffer,
            # sent with a timeout so a client that never reads cannot stall accept()
            try:
                request.settimeout(1.0)
                request.sendall(_BUSY)
            except OSError:
                pass
            self.shutdown_request(request)
            return
        try:
            super().process_request(request, client_address)
        except BaseException:
            self._slots.release()
            raise

    def process_request_thread(self, request, client_address) -> None:
        try:
            super().process_request_thread(request, client_address)
        finally:
            self._slots.release()

    def handle_error(self, request, client_address) -> None:
        if isinstance(sys.exc_info()[1], (ConnectionError, TimeoutError)):
            return
        super().handle_error(request, client_address)


class StatusServer:
    """Serves ``status()`` (a callable returning a JSON-able dict) and files in ``out_dir``."""

    def __init__(
        self,
        status: Callable[[], dict[str, Any]],
        out_dir: str,
        host: str = "127.0.0.1",
        port: int = 0,
        allow_remote: bool = False,
    ) -> None:
        if not _is_loopback(host) and not allow_remote:
            raise InputError(
                f"status endpoint: refusing to bind {host!r} beyond loopback; "
                "pass --bind ADDRESS to expose it on purpose"
            )
        if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
            raise InputError(
                f"status endpoint: port {port!r} is not 0-65535 (0: any free "
                "port); fix --status-port or [agent] status_port"
            )
        self._status = status
        self._out_dir = out_dir
        handler = self._handler()
        try:
            self._httpd = _CappedServer((host, port), handler)
        except OSError as err:  # an address this machine lacks, a port in use or reserved
            raise InputError(
                f"status endpoint: cannot listen on {host}:{port} "
                f"({err.strerror or err}); choose another --bind address or "
                "--status-port"
            ) from None
        self._thread: threading.Thread | None = None

    @property
    def address(self) -> tuple[str, int]:
        host, port = self._httpd.server_address[:2]
        return str(host), port  # an IPv4 server's address is (text, port)

    @property
    def url(self) -> str:
        host, port = self.address
        return f"http://{host}:{port}"

    def _handler(self):
        server = self

        class Handler(BaseHTTPRequestHandler):
            timeout = IDLE_TIMEOUT_S

            def setup(self) -> None:
                # StreamRequestHandler.setup's files, on sockets that keep the deadline
                self.connection = self.request
                deadline = time.monotonic() + REQUEST_DEADLINE_S
                self.rfile = io.BufferedReader(_DeadlineIO(self.connection, "rb", deadline))
                self.wfile = io.BufferedWriter(_DeadlineIO(self.connection, "wb", deadline))

            def log_message(self, fmt, *args) -> None:
                pass

            def _send(self, code, body, content_type) -> None:
                self.send_response(code)
                self.send_header("Content-Type", content_type)
                self.send_header("Content-Length", str(len(body)))
                self.send_header("Cache-Control", "no-store")
                self.end_headers()
                if self.command != "HEAD":
                    self.wfile.write(body)

            def do_GET(self):
                path = self.path.split("?", 1)[0]
                if path in ("/", "/status"):
                    body = json.dumps(server._status(), default=str).encode()
                    return self._send(200, body, "application/json")
                if path in FILES:
                    file_path = os.path.join(server._out_dir, path.lstrip("/"))
                    try:
                        with open(file_path, "rb") as f:
                            body = f.read()
                    except FileNotFoundError:
                        return self._send(404, b'{"error": "not written yet"}', "application/json")
                    return self._send(200, body, FILES[path])
                return self._send(404, b'{"error": "no such endpoint"}', "application/json")

            do_HEAD = do_GET

            def _refuse(self) -> None:
                self.send_response(405)
                self.send_header("Allow", "GET, HEAD")
                self.send_header("Content-Length", "0")
                self.end_headers()

            do_POST = do_PUT = do_DELETE = do_PATCH = _refuse

        return Handler

    def start(self) -> "StatusServer":
        thread = self._thread = threading.Thread(
            target=self._httpd.serve_forever, name="status-http", daemon=True
        )
        thread.start()
        return self

    def stop(self) -> None:
        if self._thread is not None:
            self._httpd.shutdown()
            self._thread.join(timeout=2)
            self._thread = None
        self._httpd.server_close()

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
