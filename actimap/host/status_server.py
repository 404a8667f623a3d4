"""The agent's read-only HTTP status and map endpoint.

``GET /status`` returns the live status as JSON; ``GET /semantic.json``, ``/map.yaml``,
``/map.pgm`` and ``/semantic.png`` return the latest output files.  Nothing can be written:
every other method is answered 405.  The server binds to loopback unless the caller passes
``allow_remote=True`` (the CLI does so only for an explicit ``--bind``), so starting an agent
never exposes it to the network by accident.
"""

import ipaddress
import json
import os
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

from actimap.host.errors import InputError

FILES = {
    "/semantic.json": "application/json",
    "/map.yaml": "text/yaml",
    "/map.pgm": "image/x-portable-graymap",
    "/semantic.png": "image/png",
}


def _is_loopback(host):
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


class StatusServer:
    """Serves ``status()`` (a callable returning a JSON-able dict) and files in ``out_dir``."""

    def __init__(self, status, out_dir, host="127.0.0.1", port=0, allow_remote=False):
        if not _is_loopback(host) and not allow_remote:
            raise InputError(f"status endpoint: refusing to bind {host!r} beyond loopback; "
                             "pass --bind ADDRESS to expose it on purpose")
        self._status = status
        self._out_dir = out_dir
        handler = self._handler()
        self._httpd = ThreadingHTTPServer((host, port), handler)
        self._httpd.daemon_threads = True
        self._thread = None

    @property
    def address(self):
        host, port = self._httpd.server_address[:2]
        return host, port

    @property
    def url(self):
        host, port = self.address
        return f"http://{host}:{port}"

    def _handler(self):
        server = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, fmt, *args):
                pass

            def _send(self, code, body, content_type):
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

            def _refuse(self):
                self.send_response(405)
                self.send_header("Allow", "GET, HEAD")
                self.send_header("Content-Length", "0")
                self.end_headers()

            do_POST = do_PUT = do_DELETE = do_PATCH = _refuse

        return Handler

    def start(self):
        self._thread = threading.Thread(target=self._httpd.serve_forever, name="status-http",
                                        daemon=True)
        self._thread.start()
        return self

    def stop(self):
        if self._thread is not None:
            self._httpd.shutdown()
            self._thread.join(timeout=2)
            self._thread = None
        self._httpd.server_close()

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()
        return False
