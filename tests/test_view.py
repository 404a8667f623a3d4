"""The live Foxglove view: a real WebSocket client (``websockets``, subprotocol
``foxglove.sdk.v1``) against ``actimap run --view`` on the simulated rig, decoding what it
receives with the protobuf schemas the server advertises, and checking it against the run's
own outputs and recording.  Beside it, a client that subscribes to everything and never
reads, and one that vanishes mid-run: neither may hold the agent up."""

import asyncio
import base64
import json
import socket
import struct
import subprocess
import sys
import time

import numpy as np
import pytest
import websockets
import yaml
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from PIL import Image

from actimap.host.recording import open_recording

DURATION_S = 30
TOPICS = ("/scan", "/map", "/places")


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _decoder(channel):
    """The message class of a protobuf channel, built from the schema it advertises."""
    files = descriptor_pb2.FileDescriptorSet.FromString(base64.b64decode(channel["schema"]))
    pool = descriptor_pool.DescriptorPool()
    for file in files.file:
        pool.Add(file)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(channel["schemaName"]))


async def _connect(url, deadline, **options):
    while True:
        try:
            return await websockets.connect(url, subprotocols=["foxglove.sdk.v1"], **options)
        except OSError:
            if time.monotonic() > deadline:
                raise
            await asyncio.sleep(0.05)


async def _subscribe(ws, topics):
    """Read serverInfo and advertisements; subscribe to ``topics`` (None: all)."""
    channels = {}
    while topics is None or not set(topics) <= set(channels):
        doc = json.loads(await ws.recv())
        if doc["op"] == "advertise":
            channels.update({c["topic"]: c for c in doc["channels"]})
        if doc["op"] == "advertise" and topics is None:
            break
    chosen = [c for t, c in channels.items() if topics is None or t in topics]
    await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
        {"id": i, "channelId": c["id"]} for i, c in enumerate(chosen)]}))
    return {i: c for i, c in enumerate(chosen)}


async def _watch(port):
    """Received messages by topic, decoded, until the server goes away; with a stalled
    client and a vanishing one beside."""
    url = f"ws://127.0.0.1:{port}"
    deadline = time.monotonic() + 60
    ws = await _connect(url, deadline)
    subscriptions = await _subscribe(ws, TOPICS)
    decoders = {i: _decoder(c) for i, c in subscriptions.items()}
    # Subscribes to everything and never reads: its socket fills up, the server must drop.
    stalled = await _connect(url, deadline, max_queue=1)
    await _subscribe(stalled, None)
    vanishing = await _connect(url, deadline)
    await _subscribe(vanishing, None)
    received = {t: [] for t in TOPICS}
    try:
        async for frame in ws:
            if isinstance(frame, str):
                continue
            opcode, sub = struct.unpack_from("<BI", frame)
            if opcode != 1:
                continue
            if vanishing is not None and len(received["/scan"]) == 5:
                vanishing.transport.abort()      # gone without a close handshake
                vanishing = None
            topic = subscriptions[sub]["topic"]
            received[topic].append(decoders[sub].FromString(frame[13:]))
    except websockets.ConnectionClosed:
        pass
    stalled.transport.abort()
    return received


@pytest.fixture(scope="module")
def viewed_run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("view")
    out, bag, port = folder / "out", folder / "run.mcap", _free_port()
    started = time.monotonic()
    proc = subprocess.Popen(
        [sys.executable, "-m", "actimap.host.cli", "run", "--duration", str(DURATION_S),
         "--speed", "3", "--view", str(port), "--record", str(bag), "--out", str(out),
         "--no-advertise"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        received = asyncio.run(asyncio.wait_for(_watch(port), 120))
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 0, stderr[-3000:]
    return {"out": out, "bag": bag, "received": received, "stderr": stderr,
            "wall_s": time.monotonic() - started}


def test_view_serves_on_loopback_and_never_waits_for_a_client(viewed_run):
    assert "view: ws://127.0.0.1:" in viewed_run["stderr"]
    # Paced at 3x, 30 world s take 10 s; a stalled or vanished client must not add to it.
    assert viewed_run["wall_s"] < 40


def test_scans_are_the_runs_scans(viewed_run):
    recorded = {round(m.t, 6): m.ranges for m in open_recording(viewed_run["bag"])
                if type(m).__name__ == "LaserScan"}
    scans = viewed_run["received"]["/scan"]
    assert len(scans) > 50
    for scan in scans:
        t = scan.timestamp.seconds + scan.timestamp.nanos * 1e-9
        assert scan.frame_id == "laser"
        assert np.array_equal(np.array(scan.ranges), recorded[round(t, 6)], equal_nan=True)


def test_final_grid_is_map_pgm(viewed_run):
    grid = viewed_run["received"]["/map"][-1]
    meta = yaml.safe_load((viewed_run["out"] / "map.yaml").read_text())
    with Image.open(viewed_run["out"] / "map.pgm") as pgm:
        pixels = np.flipud(np.asarray(pgm))          # row 0 at the origin, as the grid
    expected = np.full(pixels.shape, -1, np.int8)
    expected[pixels == 254] = 0
    expected[pixels == 0] = 100
    assert (grid.frame_id, grid.cell_stride, grid.fields[0].name) == ("map", 1, "occupancy")
    assert grid.cell_size.x == pytest.approx(meta["resolution"])
    assert [grid.pose.position.x, grid.pose.position.y] == pytest.approx(meta["origin"][:2])
    cells = np.frombuffer(grid.data, np.int8).reshape(-1, grid.row_stride)[:, :grid.column_count]
    assert grid.column_count == pixels.shape[1]
    assert np.array_equal(cells, expected)


def test_places_are_one_entity_per_place_naming_its_label(viewed_run):
    update = viewed_run["received"]["/places"][-1]
    places = json.loads((viewed_run["out"] / "semantic.json").read_text())["places"]
    assert places, "the 30 s run labels the bed"
    entities = {e.id: e for e in update.entities}
    assert sorted(entities) == sorted(f"place-{p['id']}" for p in places)
    for place in places:
        entity = entities[f"place-{place['id']}"]
        assert entity.frame_id == "map"
        assert entity.texts[0].text.startswith(f"{place['label']} p=")
        assert [entity.spheres[0].pose.position.x, entity.spheres[0].pose.position.y] == \
            pytest.approx(place["position"])
