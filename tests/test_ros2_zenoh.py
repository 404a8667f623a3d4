"""Live ROS 2 over Zenoh (``actimap run --ros2 ENDPOINT``), checked as an rmw_zenoh
subscriber would see it: key expressions, liveliness tokens and attachments against the
examples of rmw_zenoh's docs/design.md, then a Zenoh peer on loopback (multicast scouting
off, a pinned port) subscribed to ``/scan`` under the exact key with the RIHS01 hash that
``rosbags`` computes, decoding the CDR with stock Jazzy types and the attachment; a
subscriber that joins late still gets ``/map``; a peer that stalls and then vanishes does
not hold the run up; the agent listens on loopback only."""

import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import zenoh
import zenoh.ext
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from actimap.host.ros2_zenoh import (Qos, attachment, entity_gid, node_token,
                                     parse_attachment, publisher_token, session_config,
                                     topic_keyexpr)

JAZZY = get_typestore(Stores.ROS2_JAZZY)
STRING_HASH = JAZZY.hash_rihs01("std_msgs/msg/String")
SCAN_KEY = ("0/scan/sensor_msgs::msg::dds_::LaserScan_/"
            + JAZZY.hash_rihs01("sensor_msgs/msg/LaserScan"))
MAP_KEY = ("0/map/nav_msgs::msg::dds_::OccupancyGrid_/"
           + JAZZY.hash_rihs01("nav_msgs/msg/OccupancyGrid"))
DURATION_S = 16


# ---------------------------------------------------------------- the design document

def test_topic_key_expressions_are_the_design_documents():
    assert STRING_HASH == ("RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e"
                           "948f6b1a18")
    assert topic_keyexpr(0, "/chatter", "std_msgs/msg/String", STRING_HASH) == (
        "0/chatter/std_msgs::msg::dds_::String_/" + STRING_HASH)
    assert topic_keyexpr(0, "/robot1/chatter", "std_msgs/msg/String", STRING_HASH) == (
        "0/robot1/chatter/std_msgs::msg::dds_::String_/" + STRING_HASH)


def test_liveliness_tokens_are_the_design_documents():
    assert node_token(2, "aac3178e146ba6f1fc6e6a4085e77f21", name="listener") == (
        "@ros2_lv/2/aac3178e146ba6f1fc6e6a4085e77f21/0/0/NN/%/%/listener")
    assert publisher_token(2, "8b20917502ee955ac4476e0266340d5c", 0, 10, "/chatter",
                           "std_msgs/msg/String", STRING_HASH, Qos(depth=7),
                           name="talker") == (
        "@ros2_lv/2/8b20917502ee955ac4476e0266340d5c/0/10/MP/%/%/talker/%chatter/"
        "std_msgs::msg::dds_::String_/" + STRING_HASH + "/::,7:,:,:,,")
    # map_server's QoS: RELIABLE (the default), TRANSIENT_LOCAL (1), KEEP_LAST 1.
    assert Qos(transient_local=True, depth=1).keyexpr() == ":1:,1:,:,:,,"


def test_attachment_is_sequence_timestamp_and_gid():
    gid = entity_gid("@ros2_lv/0/x/0/1/MP/%/%/actimap/%scan")
    data = attachment(7, 1_500_000_000, gid)
    assert len(gid) == 16 and len(data) == 33
    assert data[:16] == (7).to_bytes(8, "little") + (1_500_000_000).to_bytes(8, "little")
    assert data[16] == 16
    assert parse_attachment(data) == (7, 1_500_000_000, gid)


def test_session_listens_on_loopback_with_multicast_scouting_off():
    config = session_config("tcp/127.0.0.1:7447")
    assert json.loads(config.get_json("listen/endpoints")) == ["tcp/127.0.0.1:0"]
    assert json.loads(config.get_json("connect/endpoints")) == ["tcp/127.0.0.1:7447"]
    assert json.loads(config.get_json("scouting/multicast/enabled")) is False
    assert json.loads(config.get_json("mode")) == "peer"


# ---------------------------------------------------------------- a live run

def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _peer(listen=(), connect=()):
    config = zenoh.Config()
    config.insert_json5("mode", '"peer"')
    config.insert_json5("scouting/multicast/enabled", "false")
    config.insert_json5("listen/endpoints", json.dumps(list(listen)))
    config.insert_json5("connect/endpoints", json.dumps(list(connect)))
    return zenoh.open(config)


_STALLED_PEER = """
import json, sys, time, zenoh
c = zenoh.Config()
c.insert_json5("mode", '"peer"')
c.insert_json5("scouting/multicast/enabled", "false")
c.insert_json5("connect/endpoints", json.dumps([sys.argv[1]]))
s = zenoh.open(c)
sub = s.declare_subscriber("0/**", lambda sample: None)
print("ready", flush=True)
time.sleep(600)
"""


def _listening(pid):
    """(address, port) of every TCP socket process ``pid`` listens on."""
    inodes = set()
    for fd in os.listdir(f"/proc/{pid}/fd"):
        try:
            link = os.readlink(f"/proc/{pid}/fd/{fd}")
        except OSError:
            continue
        if link.startswith("socket:["):
            inodes.add(link[8:-1])
    found = []
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        for line in Path(table).read_text().splitlines()[1:]:
            fields = line.split()
            if fields[3] == "0A" and fields[9] in inodes:        # LISTEN
                address, port = fields[1].split(":")
                raw = bytes.fromhex(address)
                if len(raw) == 4:
                    host = socket.inet_ntop(socket.AF_INET, raw[::-1])
                else:
                    words = [raw[i:i + 4][::-1] for i in range(0, 16, 4)]
                    host = socket.inet_ntop(socket.AF_INET6, b"".join(words))
                found.append((host, int(port, 16)))
    return found


@pytest.fixture(scope="module")
def ros2_run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("ros2")
    out, bag, port = folder / "out", folder / "run.mcap", _free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    session = _peer(listen=[endpoint])
    scans, tokens, maps, late_maps = [], [], [], []
    got_map = threading.Event()
    got_late = threading.Event()

    def on_map(sample):
        maps.append(sample)
        got_map.set()

    def on_late(sample):
        late_maps.append(sample)
        got_late.set()

    subscriptions = [
        session.declare_subscriber(SCAN_KEY, scans.append),
        session.declare_subscriber(MAP_KEY, on_map),
        session.liveliness().declare_subscriber(
            "@ros2_lv/0/**", lambda s: tokens.append((str(s.kind), str(s.key_expr))),
            history=True)]
    stalled = subprocess.Popen([sys.executable, "-c", _STALLED_PEER, endpoint],
                               stdout=subprocess.PIPE, text=True)
    assert stalled.stdout.readline().strip() == "ready"
    started = time.monotonic()
    proc = subprocess.Popen(
        [sys.executable, "-m", "actimap.host.cli", "run", "--duration", str(DURATION_S),
         "--speed", "4", "--ros2", endpoint, "--record", str(bag), "--out", str(out),
         "--no-advertise", "--quiet"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    late = None
    try:
        # A peer that subscribes to everything, then stops reading (its socket fills up)
        # and later vanishes without a goodbye: the agent must not wait for it.
        os.kill(stalled.pid, signal.SIGSTOP)
        deadline = time.monotonic() + 60
        while not got_map.wait(0.1) and proc.poll() is None and time.monotonic() < deadline:
            pass
        assert got_map.is_set(), f"no /map: {proc.poll()=}"
        listening = _listening(proc.pid)
        # Joins late: the advanced publisher's cache must give it the latest map.
        late = zenoh.ext.declare_advanced_subscriber(
            session, MAP_KEY, on_late,
            history=zenoh.ext.HistoryConfig(detect_late_publishers=True))
        got_late.wait(10)
        stalled.kill()
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        proc.kill()
        stalled.kill()
        stalled.wait()
    wall_s = time.monotonic() - started
    if late is not None:
        late.undeclare()
    for subscription in subscriptions:
        subscription.undeclare()
    session.close()
    assert proc.returncode == 0, stderr[-3000:]
    return {"out": out, "bag": bag, "scans": scans, "tokens": tokens, "maps": maps,
            "late_maps": late_maps, "listening": listening, "wall_s": wall_s,
            "summary": json.loads(stdout)}


def _bag_scans(bag):
    with AnyReader([Path(bag)]) as reader:
        wanted = [c for c in reader.connections if c.topic == "/scan"]
        return [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(wanted)]


def test_scan_arrives_under_the_exact_key_as_cdr_with_its_attachment(ros2_run):
    samples = ros2_run["scans"]
    recorded = _bag_scans(ros2_run["bag"])
    assert len(samples) == len(recorded) > 100
    tokens = {key for kind, key in ros2_run["tokens"] if kind == "SampleKind.PUT"}
    scan_token = next(k for k in tokens if "/MP/" in k and "/%scan/" in k)
    for number, (sample, bag_scan) in enumerate(zip(samples, recorded), start=1):
        assert str(sample.key_expr) == SCAN_KEY
        scan = JAZZY.deserialize_cdr(sample.payload.to_bytes(), "sensor_msgs/msg/LaserScan")
        np.testing.assert_array_equal(scan.ranges, bag_scan.ranges)
        assert scan.header.frame_id == "laser"
        sequence_number, stamp_ns, gid = parse_attachment(sample.attachment.to_bytes())
        assert sequence_number == number
        assert stamp_ns == scan.header.stamp.sec * 10**9 + scan.header.stamp.nanosec
        assert gid == entity_gid(scan_token)


def test_liveliness_tokens_announce_the_node_and_each_publisher(ros2_run):
    put = [key for kind, key in ros2_run["tokens"] if kind == "SampleKind.PUT"]
    gone = {key for kind, key in ros2_run["tokens"] if kind == "SampleKind.DELETE"}
    node = [k for k in put if "/NN/" in k]
    assert len(node) == 1
    zid = node[0].split("/")[2]
    assert node[0] == node_token(0, zid)
    scan_hash = SCAN_KEY.rsplit("/", 1)[1]
    map_hash = MAP_KEY.rsplit("/", 1)[1]
    publishers = {k.split("/")[9]: k for k in put if "/MP/" in k}
    assert publishers["%scan"] == publisher_token(
        0, zid, 0, int(publishers["%scan"].split("/")[4]), "/scan",
        "sensor_msgs/msg/LaserScan", scan_hash, Qos())
    assert publishers["%scan"].endswith("/::,10:,:,:,,")
    assert publishers["%map"] == publisher_token(
        0, zid, 0, int(publishers["%map"].split("/")[4]), "/map",
        "nav_msgs/msg/OccupancyGrid", map_hash, Qos(transient_local=True, depth=1))
    assert {"%tf", "%tf_static", "%odom", "%imu%waist", "%semantic%places",
            "%activity"} <= set(publishers)
    # A node that stops withdraws its tokens.
    assert set(put) <= gone


def test_a_late_subscriber_gets_the_latest_map(ros2_run):
    assert ros2_run["late_maps"], "the late subscriber got no /map"
    first = ros2_run["late_maps"][0]
    grid = JAZZY.deserialize_cdr(first.payload.to_bytes(), "nav_msgs/msg/OccupancyGrid")
    assert grid.info.width * grid.info.height == len(grid.data) > 0
    # The cached map is one the first subscriber also received.
    payloads = {m.payload.to_bytes() for m in ros2_run["maps"]}
    assert first.payload.to_bytes() in payloads


def test_final_map_is_map_pgm(ros2_run):
    from PIL import Image

    grid = JAZZY.deserialize_cdr(ros2_run["maps"][-1].payload.to_bytes(),
                                 "nav_msgs/msg/OccupancyGrid")
    with Image.open(ros2_run["out"] / "map.pgm") as pgm:
        pixels = np.flipud(np.asarray(pgm))
    cells = np.full(pixels.shape, -1, np.int8)
    cells[pixels == 254] = 0
    cells[pixels == 0] = 100
    np.testing.assert_array_equal(grid.data.reshape(grid.info.height, grid.info.width), cells)


def test_a_stalled_then_vanished_peer_does_not_hold_the_run_up(ros2_run):
    assert ros2_run["summary"]["world_s"] >= DURATION_S - 0.5
    # 16 world s paced at 4x: ~4 s, plus start-up and a loaded machine's slack.
    assert ros2_run["wall_s"] < 90


def test_the_agent_listens_on_loopback_only(ros2_run):
    assert ros2_run["listening"]
    assert {host for host, _ in ros2_run["listening"]} == {"127.0.0.1"}


@pytest.mark.parametrize("endpoint", ["garbage", "tcp/127.0.0.1:99999", "tcp/:7447"])
def test_a_malformed_endpoint_is_one_clear_error(endpoint):
    from actimap.host.errors import InputError
    from actimap.host.ros2_zenoh import Ros2Node

    with pytest.raises(InputError, match="--ros2"):
        Ros2Node(None, endpoint=endpoint)


def test_ros_domain_id_is_checked(monkeypatch):
    from actimap.host.errors import InputError
    from actimap.host.ros2_zenoh import domain_id_from_env

    monkeypatch.setenv("ROS_DOMAIN_ID", "7")
    assert domain_id_from_env() == 7
    monkeypatch.setenv("ROS_DOMAIN_ID", "300")
    with pytest.raises(InputError, match="0 to 232"):
        domain_id_from_env()
