"""Zeroconf advert and discovery, kept on loopback (never the LAN)."""

from actimap.host.discovery import Advertiser, discover

LOOPBACK = ["127.0.0.1"]


def test_an_advertised_agent_is_discovered_with_its_txt_record():
    with Advertiser("testbot-7", 45678, interfaces=LOOPBACK):
        found = discover(timeout_s=1.5, interfaces=LOOPBACK)
    mine = [agent for agent in found if agent["id"] == "testbot-7"]
    assert mine, f"agent not discovered; found {found}"
    assert mine[0]["port"] == 45678
    assert mine[0]["address"] == "127.0.0.1"
    assert mine[0]["version"]


def test_txt_record_starts_with_txtvers():
    advert = Advertiser("a1", 1234, interfaces=LOOPBACK)
    keys = list(advert.info.properties)
    assert keys[0] == b"txtvers"
    assert set(keys) == {b"txtvers", b"id", b"ver"}
