"""``actimap bench pipeline [--view] [--ros2]``: the real-time factor of the whole host
pipeline on one core, and what watching it costs.

A recorded session is replayed through a fresh :class:`~host.pipeline.Pipeline` — motion
recognition for three nodes, colour tracking, SLAM and the semantic map — with no emulator
running, and the world seconds it covers are divided by the CPU seconds the replay takes.
The recording is ``$ACTIMAP_BENCH_RECORDING`` if set (e.g. one made with
``actimap run --record FILE``); otherwise a ROS 2 bag (what ``run --record FILE.mcap``
writes) is made first, untimed, from the default world's person with the robot parked at
its start (``tools.emulators.feed``), so the figure never depends on a file lying around.
Per-stage CPU seconds come from the pipeline's own accounting; "decode" is reading the
recording back as a replay does, message by message, opening it included.

``--view`` replays once more with the live Foxglove view attached and one WebSocket client
subscribed to every topic; ``--ros2`` with the ROS 2 node on Zenoh and one peer subscribed
to every topic, each client in a process of its own, as Foxglove or a ROS tool is.  Their
cost is the pipeline thread's extra CPU as a share of the pipeline's own (the SDK and Zenoh
send from their own threads); the goal is 10 %.  All passes are timed on the pipeline
thread (``time.thread_time``), so the other threads' work — sending, the client — is not
counted as the pipeline's; every figure is the fastest of three alternating passes.  The
cost is the difference of two passes, so it counts what the watcher does to the
pipeline's own work too (caches), and swings with the machine's load; beside it, the CPU
of the watcher's own calls alone, a steadier figure.
"""

import math
import os
import subprocess
import sys
import tempfile
import time

from actimap.host.recording import open_recording
from actimap.tools.bench import Figure

GOAL = 50.0
#: The most the view or the ROS 2 node may add to the pipeline thread's CPU (%).
WATCH_GOAL_PERCENT = 10.0
#: Passes of each kind (the read, the pipeline alone, with the view or node), each figure
#: the fastest of them.
REPEATS = 3


def _record(path, world_s):
    from actimap.host.commands.replay import pipeline_for
    from actimap.host.rosbag import BagRecorder
    from actimap.tools.emulators.feed import SimFeed

    metadata = {"camera": {"width": 320, "height": 240, "hfov_deg": 90.0}}
    pipeline = pipeline_for(metadata)
    feed = SimFeed(seed=0)
    with BagRecorder(
        path, pipeline, metadata, laser_pose=pipeline.slam.config.laser_pose
    ) as recorder:
        for message in feed.messages(0.0, world_s):
            recorder.write(message)
            recorder.on_record(message, pipeline.process(message))


def _replay(header, messages, observers=()):
    """(pipeline, its thread's CPU seconds, the observers' share of them, messages they
    sent) for processing ``messages`` with ``observers`` attached: factories taking the
    pipeline and returning the observer and its client's process, ended with the pass."""
    from actimap.host.commands.replay import pipeline_for

    pipeline = pipeline_for(header)
    attached = [make(pipeline) for make in observers]
    clock = time.thread_time
    observing = 0.0
    started = clock()
    for message in messages:
        records = pipeline.process(message)
        if attached:
            before = clock()
            for observer, _ in attached:
                observer.on_record(message, records)
            observing += clock() - before
    records = pipeline.finish()
    before = clock()
    for observer, _ in attached:
        observer.on_finish(records)
    observing += clock() - before
    seconds = max(clock() - started, 1e-9)
    sent = 0
    for observer, client in attached:
        observer.close()
        client.kill()
        client.wait()
        sent += sum(observer.sent.values())
    return pipeline, seconds, observing, sent


_CLIENT = """
import json, sys
from websockets.sync.client import connect
with connect(sys.argv[1], subprotocols=["foxglove.sdk.v1"], max_size=None) as ws:
    channels = []
    while not channels:
        doc = json.loads(ws.recv())
        if doc.get("op") == "advertise":
            channels = doc["channels"]
    ws.send(json.dumps({"op": "subscribe", "subscriptions": [
        {"id": i, "channelId": c["id"]} for i, c in enumerate(channels)]}))
    try:
        for _ in ws:      # until the view stops
            pass
    except Exception:
        pass
"""


def _view(pipeline):
    """The live view on a free loopback port, and one WebSocket client subscribed to every
    topic in a process of its own, as Foxglove is."""
    from actimap.host.view import LiveView

    view = LiveView(pipeline, port=0)
    client = subprocess.Popen([sys.executable, "-c", _CLIENT, view.url])
    deadline = time.monotonic() + 10.0
    while not view.scan.has_sinks() and time.monotonic() < deadline:
        time.sleep(0.01)
    return view, client


_PEER = """
import json, sys, zenoh
config = zenoh.Config()
config.insert_json5("mode", '"peer"')
config.insert_json5("scouting/multicast/enabled", "false")
config.insert_json5("listen/endpoints", json.dumps([sys.argv[1]]))
session = zenoh.open(config)
subscriber = session.declare_subscriber("0/**", lambda sample: None)
print("ready", flush=True)
sys.stdin.read()          # until the bench ends it
"""


def _ros2(pipeline):
    """The ROS 2 node, and one Zenoh peer subscribed to every topic (``0/**``) in a process
    of its own, as a ROS tool is."""
    from actimap.host.ros2_zenoh import Ros2Node

    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    peer = subprocess.Popen(
        [sys.executable, "-c", _PEER, endpoint],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    peer.stdout.readline()
    node = Ros2Node(pipeline, endpoint=endpoint)
    deadline = time.monotonic() + 5.0
    while not node.publishers["/scan"].matched and time.monotonic() < deadline:
        time.sleep(0.01)
    return node, peer


def _free_port():
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _read_s(path):
    """CPU seconds of reading the recording at ``path`` as a replay reads it, one message
    after another, opening it included.  Not into a list: holding 20 000 messages, which
    the garbage collector walks again and again, cost up to half as much again (240 world
    s: 0.28 s streaming, 0.36-0.45 s into a list), and a replay takes each message as it
    is read."""
    started = time.thread_time()
    for _ in open_recording(path):
        pass
    return time.thread_time() - started


def measure(quick: bool = False, view: bool = False, ros2: bool = False) -> list[Figure]:
    path = os.environ.get("ACTIMAP_BENCH_RECORDING")
    watches = {
        name: make
        for name, make, asked in (("view", _view, view), ("ROS 2 node", _ros2, ros2))
        if asked
    }
    decode_s = alone_s = math.inf
    watched = {name: (math.inf, math.inf, 0) for name in watches}
    with tempfile.TemporaryDirectory() as folder:
        if not path:
            path = os.path.join(folder, "session.mcap")
            _record(path, 40.0 if quick else 240.0)
        recording = open_recording(path)
        header, messages = recording.header, list(recording)
        # Each pass reads the recording, then replays it alone and with each watcher: a
        # read timed inside a replay left a difference of two noisy numbers.  On a shared
        # machine one pass can take twice another's CPU (caches, frequency, the other
        # sessions): the passes alternate and each figure is the fastest of its kind.
        for _ in range(REPEATS):
            decode_s = min(decode_s, _read_s(path))
            replayed, seconds, _, _ = _replay(header, messages)
            if seconds < alone_s:
                pipeline, alone_s = replayed, seconds
            for name, make in watches.items():
                _, seconds, observing, sent = _replay(header, messages, [make])
                fastest, calls, _ = watched[name]
                watched[name] = (min(fastest, seconds), min(calls, observing), sent)
    read_share = alone_s / (alone_s + decode_s)
    span = pipeline.t - pipeline.first_t
    kind = "bag" if path.endswith(".mcap") or os.path.isdir(path) else "JSON Lines"
    figures = [
        Figure(
            "real-time factor, full pipeline (one core)",
            span / alone_s,
            "x",
            f"goal >= {GOAL:g}x; {span:.0f} world s, {len(messages)} messages",
        ),
        Figure(
            "real-time factor incl. reading the recording",
            read_share * span / alone_s,
            "x",
            f"{100.0 * read_share:.0f} % of the pipeline alone (goal >= 80 %); {kind}",
        ),
    ]
    for stage, cpu in pipeline.stage_seconds.items():
        figures.append(Figure(f"  {stage} CPU share", 100.0 * cpu / alone_s, "%", f"{cpu:.2f} s"))
    figures.append(Figure("  decode CPU", decode_s, "s", f"{len(messages)} messages"))
    for name, (seconds, observing, sent) in watched.items():
        figures.append(
            Figure(
                f"{name} cost, every topic subscribed",
                100.0 * (seconds - alone_s) / alone_s,
                "%",
                f"goal <= {WATCH_GOAL_PERCENT:g} %; {seconds - alone_s:.2f} s "
                f"over {span:.0f} world s, {sent} messages sent",
            )
        )
        figures.append(
            Figure(
                f"  {name}'s own calls",
                100.0 * observing / alone_s,
                "%",
                f"{observing:.2f} s in on_record/on_finish",
            )
        )
    return figures
