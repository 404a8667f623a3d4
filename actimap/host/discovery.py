"""Finding actimap agents on the network with zeroconf (mDNS/DNS-SD).

An agent advertises ``_actimap._tcp.local.`` with TXT ``txtvers=1`` first, then ``id``
and ``ver`` (conventions.md: never repeat host or port in TXT, they are in SRV).  The
advertised port is the agent's read-only HTTP status endpoint.  Both sides take an
``interfaces`` argument so tests can stay on loopback and never touch the LAN.
"""

import socket
import time
from collections.abc import Sequence
from typing import Any

from zeroconf import IPVersion, ServiceBrowser, ServiceInfo, ServiceListener, Zeroconf

from actimap.host import __version__

SERVICE_TYPE = "_actimap._tcp.local."


def _zeroconf(interfaces):
    if interfaces is None:
        return Zeroconf(ip_version=IPVersion.V4Only)
    return Zeroconf(interfaces=list(interfaces), ip_version=IPVersion.V4Only)


class Advertiser:
    """Registers one agent's service record for as long as it runs."""

    def __init__(
        self,
        agent_id: str,
        port: int,
        address: str = "127.0.0.1",
        interfaces: Sequence[str] | None = None,
    ) -> None:
        self.agent_id = agent_id
        self.port = port
        self.address = address
        self._interfaces = interfaces
        self._zc: Zeroconf | None = None
        self.info = ServiceInfo(
            SERVICE_TYPE,
            f"actimap-{agent_id}.{SERVICE_TYPE}",
            addresses=[socket.inet_aton(address)],
            port=port,
            properties={"txtvers": "1", "id": agent_id, "ver": __version__},
            server=f"actimap-{agent_id}.local.",
        )

    def start(self) -> "Advertiser":
        zc = self._zc = _zeroconf(self._interfaces)
        zc.register_service(self.info)
        return self

    def stop(self) -> None:
        if self._zc is not None:
            try:
                self._zc.unregister_service(self.info)
            finally:
                self._zc.close()
                self._zc = None

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()


class _Collector(ServiceListener):
    def __init__(self) -> None:
        self.names: list[str] = []

    def add_service(self, zc, type_, name) -> None:
        self.names.append(name)

    def update_service(self, zc, type_, name) -> None:
        pass

    def remove_service(self, zc, type_, name) -> None:
        pass


def agent_record(info: ServiceInfo) -> dict[str, Any]:
    """A plain dict for one resolved service: id, version, address, port, name."""
    props = {k.decode(): (v.decode() if v is not None else "") for k, v in info.properties.items()}
    addresses = info.parsed_addresses()
    return {
        "name": info.name,
        "id": props.get("id", ""),
        "version": props.get("ver", ""),
        "address": addresses[0] if addresses else "",
        "port": info.port,
    }


def discover(
    timeout_s: float = 2.0, interfaces: Sequence[str] | None = None
) -> list[dict[str, Any]]:
    """Browse for ``timeout_s`` seconds and return the agents found, sorted by id."""
    zc = _zeroconf(interfaces)
    try:
        collector = _Collector()
        browser = ServiceBrowser(zc, SERVICE_TYPE, collector)
        time.sleep(timeout_s)
        browser.cancel()
        found = []
        for name in dict.fromkeys(collector.names):
            info = zc.get_service_info(SERVICE_TYPE, name, timeout=1000)
            if info is not None:
                found.append(agent_record(info))
        return sorted(found, key=lambda rec: rec["id"])
    finally:
        zc.close()
