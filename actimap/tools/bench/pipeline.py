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
recording back, opening it included.

``--view`` replays once more with the live Foxglove view attached and one WebSocket client
subscribed to every topic; ``--ros2`` with the ROS 2 node on Zenoh and one peer subscribed
to every topic.  Their cost is the pipeline thread's extra CPU as a share of the pipeline's
own (the SDK and Zenoh send from their own threads), each the fastest of three alternating
passes; the goal is 10 %.  All passes are
timed on the pipeline thread (``time.thread_time``), so the other threads' work — sending,
the client — is not counted as the pipeline's.
"""

import json
import math
import os
import tempfile
import threading
import time

from actimap.host.recording import open_recording
from actimap.tools.bench import Figure

GOAL = 50.0
#: The most the view or the ROS 2 node may add to the pipeline thread's CPU (%).
WATCH_GOAL_PERCENT = 10.0
#: Passes with and without the view or node, each figure the fastest of them.
WATCH_REPEATS = 3


def _record(path, world_s):
    from actimap.host.commands.replay import pipeline_for
    from actimap.host.rosbag import BagRecorder
    from actimap.tools.emulators.feed import SimFeed

    metadata = {"camera": {"width": 320, "height": 240, "hfov_deg": 90.0}}
    pipeline = pipeline_for(metadata)
    feed = SimFeed(seed=0)
    with BagRecorder(path, pipeline, metadata,
                     laser_pose=pipeline.slam.config.laser_pose) as recorder:
        for message in feed.messages(0.0, world_s):
            recorder.write(message)
            recorder.on_record(message, pipeline.process(message))


def _replay(header, messages, observers=()):
    """(pipeline, its thread's CPU seconds, messages the observers sent) for processing
    ``messages`` with ``observers`` (factories taking the pipeline) attached."""
    from actimap.host.commands.replay import pipeline_for

    pipeline = pipeline_for(header)
    attached = [make(pipeline) for make in observers]
    started = time.thread_time()
    for message in messages:
        records = pipeline.process(message)
        for observer in attached:
            observer.on_record(message, records)
    records = pipeline.finish()
    for observer in attached:
        observer.on_finish(records)
    seconds = max(time.thread_time() - started, 1e-9)
    sent = 0
    for observer in attached:
        observer.close()
        sent += sum(observer.sent.values())
    return pipeline, seconds, sent


def _view(pipeline):
    """A live view on a free loopback port with one client subscribed to every topic."""
    from websockets.sync.client import connect

    from actimap.host.view import LiveView

    view = LiveView(pipeline, port=0)
    ws = connect(view.url, subprotocols=["foxglove.sdk.v1"])
    channels = []
    while not channels:
        doc = json.loads(ws.recv())
        if doc.get("op") == "advertise":
            channels = doc["channels"]
    ws.send(json.dumps({"op": "subscribe", "subscriptions": [
        {"id": i, "channelId": c["id"]} for i, c in enumerate(channels)]}))

    def drain():
        try:
            for _ in ws:
                pass
        except Exception:   # the server stopped: the bench is over
            pass

    threading.Thread(target=drain, daemon=True).start()
    deadline = time.monotonic() + 5.0
    while not view.scan.has_sinks() and time.monotonic() < deadline:
        time.sleep(0.01)
    return view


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


class _Ros2Watched:
    """The ROS 2 node with one Zenoh peer, in a process of its own as a ROS tool would
    be, subscribed to every topic (``0/**``)."""

    def __init__(self, pipeline):
        import subprocess
        import sys

        from actimap.host.ros2_zenoh import Ros2Node

        endpoint = f"tcp/127.0.0.1:{_free_port()}"
        self.peer = subprocess.Popen([sys.executable, "-c", _PEER, endpoint],
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        self.peer.stdout.readline()
        self.node = Ros2Node(pipeline, endpoint=endpoint)
        deadline = time.monotonic() + 5.0
        while not self.node.publishers["/scan"].matched and time.monotonic() < deadline:
            time.sleep(0.01)

    def on_record(self, message, records):
        self.node.on_record(message, records)

    def on_finish(self, records):
        self.node.on_finish(records)

    @property
    def sent(self):
        return self.node.sent

    def close(self):
        self.node.close()
        self.peer.kill()
        self.peer.wait()


def _free_port():
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def measure(quick=False, view=False, ros2=False):
    path = os.environ.get("ACTIMAP_BENCH_RECORDING")
    with tempfile.TemporaryDirectory() as folder:
        if not path:
            path = os.path.join(folder, "session.mcap")
            _record(path, 40.0 if quick else 240.0)
        # Read everything first, then time the pipeline alone: subtracting a separately
        # timed read from a timed replay left a difference of two noisy numbers.
        started = time.thread_time()
        recording = open_recording(path)
        messages = list(recording)
        decode_s = time.thread_time() - started
        pipeline, pure_s, _ = _replay(recording.header, messages)
        read_share = pure_s / (pure_s + decode_s)     # of two passes run side by side
        alone_s = pure_s
        watches = {name: make for name, make, asked in
                   (("view", _view, view), ("ROS 2 node", _Ros2Watched, ros2)) if asked}
        watched = {name: (math.inf, 0) for name in watches}
        # On a shared machine one pass can take twice another's CPU (caches, frequency):
        # alternate the passes and keep each one's fastest.
        for _ in range(WATCH_REPEATS if watches else 0):
            alone_s = min(alone_s, _replay(recording.header, messages)[1])
            for name, make in watches.items():
                _, seconds, sent = _replay(recording.header, messages, [make])
                watched[name] = min(watched[name], (seconds, sent))
    span = pipeline.t - pipeline.first_t
    kind = "bag" if path.endswith(".mcap") or os.path.isdir(path) else "JSON Lines"
    figures = [
        Figure("real-time factor, full pipeline (one core)", span / pure_s, "x",
               f"goal >= {GOAL:g}x; {span:.0f} world s, {len(messages)} messages"),
        Figure("real-time factor incl. reading the recording", read_share * span / pure_s, "x",
               f"{100.0 * read_share:.0f} % of the pipeline alone (goal >= 80 %); {kind}"),
    ]
    for stage, cpu in pipeline.stage_seconds.items():
        figures.append(Figure(f"  {stage} CPU share", 100.0 * cpu / pure_s, "%",
                              f"{cpu:.2f} s"))
    figures.append(Figure("  decode CPU", decode_s, "s", f"{len(messages)} messages"))
    for name, (seconds, sent) in watched.items():
        figures.append(Figure(f"{name} cost, every topic subscribed",
                              100.0 * (seconds - alone_s) / alone_s, "%",
                              f"goal <= {WATCH_GOAL_PERCENT:g} %; {seconds - alone_s:.2f} s "
                              f"over {span:.0f} world s, {sent} messages sent"))
    return figures
