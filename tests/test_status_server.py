"""The status endpoint: JSON status and map files over loopback HTTP, read-only."""

import json
import select
import socket
import struct
import threading
import time
import urllib.error
import urllib.request

import pytest

from actimap.host import status_server
from actimap.host.errors import InputError
from actimap.host.status_server import StatusServer


def _get(url):
    with urllib.request.urlopen(url, timeout=5) as reply:
        return reply.status, reply.read()


def test_status_and_files_are_served(tmp_path):
    (tmp_path / "semantic.json").write_text('{"version": 1, "places": []}')
    with StatusServer(lambda: {"world_time_s": 12.5, "places": 0}, str(tmp_path)) as server:
        assert server.address[0] == "127.0.0.1"
        status, body = _get(server.url + "/status")
        assert status == 200 and json.loads(body)["world_time_s"] == 12.5
        status, body = _get(server.url + "/semantic.json")
        assert json.loads(body)["version"] == 1
        with pytest.raises(urllib.error.HTTPError) as missing:
            _get(server.url + "/map.pgm")
        assert missing.value.code == 404


def test_no_write_operations(tmp_path):
    with StatusServer(lambda: {}, str(tmp_path)) as server:
        for method in ("POST", "PUT", "DELETE", "PATCH"):
            request = urllib.request.Request(server.url + "/status", data=b"{}", method=method)
            with pytest.raises(urllib.error.HTTPError) as refused:
                urllib.request.urlopen(request, timeout=5)
            assert refused.value.code == 405


def test_refuses_to_bind_beyond_loopback_without_explicit_bind(tmp_path):
    with pytest.raises(InputError, match="--bind"):
        StatusServer(lambda: {}, str(tmp_path), host="0.0.0.0")
    server = StatusServer(lambda: {}, str(tmp_path), host="0.0.0.0", allow_remote=True)
    server.stop()


def _raw(server):
    return socket.create_connection(server.address, timeout=5)


def _read_all(sock):
    chunks = []
    while True:
        chunk = sock.recv(65536)
        if not chunk:
            return b"".join(chunks)
        chunks.append(chunk)


def _wait_for_threads(baseline, timeout_s=5.0):
    deadline = time.monotonic() + timeout_s
    while threading.active_count() > baseline and time.monotonic() < deadline:
        time.sleep(0.02)


def test_clients_that_hang_up_early_leave_no_traceback(tmp_path, capfd):
    big = {"blob": "x" * 4_000_000}      # a reply far larger than the socket buffers
    with StatusServer(lambda: big, str(tmp_path)) as server:
        baseline = threading.active_count()
        for _ in range(5):
            sock = _raw(server)
            sock.sendall(b"GET /status HTTP/1.0\r\n\r\n")
            # close with a reset, before reading a byte of the reply
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
            sock.close()
        sock = _raw(server)
        sock.sendall(b"GET /stat")          # half a request line, then gone
        sock.close()
        _wait_for_threads(baseline)
        status, body = _get(server.url + "/status")
        assert status == 200 and len(body) > 4_000_000
    err = capfd.readouterr().err
    assert "Traceback" not in err and "BrokenPipe" not in err and "ConnectionReset" not in err


def test_idle_connections_are_closed(tmp_path, monkeypatch):
    monkeypatch.setattr(status_server, "IDLE_TIMEOUT_S", 0.5)
    with StatusServer(lambda: {}, str(tmp_path)) as server:
        silent = _raw(server)
        partial = _raw(server)
        partial.sendall(b"GET /status HTTP/1.0\r\n")    # headers never finished
        start = time.monotonic()
        assert _read_all(silent) == b""
        _read_all(partial)
        assert time.monotonic() - start < 3
        silent.close()
        partial.close()


def test_the_limits_are_a_few_seconds_and_a_few_connections():
    assert 1 <= status_server.IDLE_TIMEOUT_S <= 10
    assert 4 <= status_server.MAX_CONNECTIONS <= 64


def test_connections_beyond_the_cap_are_refused_politely(tmp_path, monkeypatch):
    monkeypatch.setattr(status_server, "IDLE_TIMEOUT_S", 10.0)
    with StatusServer(lambda: {"ok": 1}, str(tmp_path)) as server:
        held = [_raw(server) for _ in range(status_server.MAX_CONNECTIONS)]
        time.sleep(0.3)                     # all accepted and holding a slot
        extra = _raw(server)
        reply = _read_all(extra)
        extra.close()
        assert reply.startswith(b"HTTP/1.0 503 ")
        assert json.loads(reply.split(b"\r\n\r\n", 1)[1])["error"].startswith("too many")
        held.pop().close()                  # a slot frees: the next client is served
        deadline = time.monotonic() + 3
        while True:
            sock = _raw(server)
            sock.sendall(b"GET /status HTTP/1.0\r\n\r\n")
            reply = _read_all(sock)
            sock.close()
            if reply.startswith(b"HTTP/1.0 200") or time.monotonic() > deadline:
                break
            time.sleep(0.05)
        assert reply.startswith(b"HTTP/1.0 200")
        assert json.loads(reply.split(b"\r\n\r\n", 1)[1]) == {"ok": 1}
        for sock in held:
            sock.close()


def test_a_client_that_trickles_bytes_is_closed_at_the_deadline(tmp_path, monkeypatch):
    """A header byte every 0.2 s keeps a 0.5 s idle timeout at bay forever; the 1 s
    deadline on the whole connection closes it anyway, unanswered, and the server serves
    others meanwhile."""
    monkeypatch.setattr(status_server, "IDLE_TIMEOUT_S", 0.5)
    monkeypatch.setattr(status_server, "REQUEST_DEADLINE_S", 1.0)
    with StatusServer(lambda: {"ok": 1}, str(tmp_path)) as server:
        drip = _raw(server)
        start = time.monotonic()
        served_meanwhile = None
        for k in range(50):                      # 10 s of trickle, unless it is closed
            try:
                drip.sendall(b"a" if k else b"GET /status HTTP/1.0\r\nX-Slow: ")
            except OSError:
                break
            if select.select([drip], [], [], 0.2)[0]:
                break                            # readable: the server closed it
            if k == 2:
                served_meanwhile = _get(server.url + "/status")
        closed_after_s = time.monotonic() - start
        try:
            reply = drip.recv(4096)
        except ConnectionResetError:
            reply = b""
        drip.close()
        assert reply == b"" and 0.9 <= closed_after_s < 2.0
        assert served_meanwhile == (200, b'{"ok": 1}')


def test_the_deadline_outlasts_the_idle_timeout_by_a_reply_or_two():
    assert status_server.IDLE_TIMEOUT_S < status_server.REQUEST_DEADLINE_S <= 60
