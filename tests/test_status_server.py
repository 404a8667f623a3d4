"""The status endpoint: JSON status and map files over loopback HTTP, read-only."""

import json
import urllib.error
import urllib.request

import pytest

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
