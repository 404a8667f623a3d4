"""Opening a Zenoh session the way every fleet participant does (docs/fleet.md).

Multicast and gossip scouting off: a participant talks to exactly the endpoints it was
given (``--connect``, ``--listen``) and to nothing it discovered on the LAN, so nothing
listens beyond what the user named and tests stay on loopback.  The roles:

- the fleet service is a Zenoh **router** (as ``zenohd`` is): agents and tools meet at it,
  and it routes a query for ``actimap/<home>/<agent>/semantic`` to that agent;
- an agent is a **peer** linked to the router: a peer opens even when its endpoint is
  unreachable (Zenoh keeps retrying in the background), so the robot runs on without the
  fleet; :func:`connected` says whether it is linked now;
- a one-shot tool (``fleet status``, a test asking an agent) is a **client**: it fails at
  once when no router answers, which is what its user wants to know.
"""

from __future__ import annotations

import json
import re
from collections.abc import Sequence

import zenoh

from actimap.host.errors import ActimapError, InputError

#: Where the fleet service listens by default (Zenoh's own default port, on loopback).
DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
_ENDPOINT_RE = re.compile(r"^(tcp|udp|tls|quic|ws)/(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.\-]+):\d{1,5}$")


def check_endpoint(endpoint: str, option: str) -> str:
    """A Zenoh endpoint ``proto/host:port``; InputError naming the option otherwise."""
    match = _ENDPOINT_RE.match(endpoint or "")
    if not match or not 0 <= int(endpoint.rsplit(":", 1)[1]) <= 65535:
        raise InputError(
            f"{option} {endpoint!r}: expected a Zenoh endpoint such as {DEFAULT_ENDPOINT}"
        )
    return endpoint


def open_session(
    connect: Sequence[str] = (), listen: Sequence[str] = (), mode: str = "peer"
) -> zenoh.Session:
    """A ``mode`` session (peer, router or client) linked to ``connect`` and listening on
    ``listen`` only."""
    config = zenoh.Config()
    config.insert_json5("mode", json.dumps(mode))
    config.insert_json5("scouting/multicast/enabled", "false")
    config.insert_json5("scouting/gossip/enabled", "false")
    config.insert_json5("connect/endpoints", json.dumps(list(connect)))
    config.insert_json5("listen/endpoints", json.dumps(list(listen)))
    try:
        return zenoh.open(config)
    except zenoh.ZError as err:
        where = ", ".join(list(listen) + list(connect))
        reason = " ".join(str(err).split(" at /")[0].split())[:160]
        raise ActimapError(f"cannot open a Zenoh {mode} session with {where} ({reason})") from None


def connected(session: zenoh.Session) -> bool:
    """Whether any peer or router is linked to ``session`` right now."""
    info = session.info
    return bool(list(info.peers_zid()) or list(info.routers_zid()))
