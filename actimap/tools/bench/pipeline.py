"""``actimap bench pipeline``: the real-time factor of the whole host pipeline on one core.

A recorded session is replayed through a fresh :class:`~host.pipeline.Pipeline` — motion
recognition for three nodes, colour tracking, SLAM and the semantic map — with no emulator
running, and the world seconds it covers are divided by the CPU seconds the replay takes.
The recording is ``$ACTIMAP_BENCH_RECORDING`` if set (e.g. one made with
``actimap run --record FILE``); otherwise one is made first, untimed, from the default
world's person with the robot parked at its start (``tools.emulators.feed``), so the
figure never depends on a file being lying around.  Per-stage CPU seconds come from the
pipeline's own accounting; "decode" is reading the recording back.
"""

import os
import tempfile
import time

from actimap.host.recording import Recorder, Recording
from actimap.tools.bench import Figure

GOAL = 50.0


def _record(path, world_s):
    from actimap.tools.emulators.feed import SimFeed

    feed = SimFeed(seed=0)
    with Recorder(path, metadata={"camera": {"width": 320, "height": 240,
                                             "hfov_deg": 90.0}}) as recorder:
        for message in feed.messages(0.0, world_s):
            recorder.write(message)


def measure(quick=False):
    from actimap.host.commands.replay import pipeline_for

    path = os.environ.get("ACTIMAP_BENCH_RECORDING")
    with tempfile.TemporaryDirectory() as folder:
        if not path:
            path = os.path.join(folder, "session.jsonl")
            _record(path, 40.0 if quick else 240.0)
        # Read everything first, then time the pipeline alone: subtracting a separately
        # timed read from a timed replay left a difference of two noisy numbers.
        recording = Recording(path)
        started = time.process_time()
        messages = list(recording)
        decode_s = time.process_time() - started
        pipeline = pipeline_for(recording.header)
        started = time.process_time()
        for message in messages:
            pipeline.process(message)
        pipeline.finish()
        pure_s = max(time.process_time() - started, 1e-9)
    span = pipeline.t - pipeline.first_t
    figures = [
        Figure("real-time factor, full pipeline (one core)", span / pure_s, "x",
               f"goal >= {GOAL:g}x; {span:.0f} world s, {len(messages)} messages"),
        Figure("real-time factor incl. reading the recording", span / (pure_s + decode_s), "x"),
    ]
    for stage, cpu in pipeline.stage_seconds.items():
        figures.append(Figure(f"  {stage} CPU share", 100.0 * cpu / pure_s, "%",
                              f"{cpu:.2f} s"))
    figures.append(Figure("  decode CPU", decode_s, "s", f"{len(messages)} messages"))
    return figures
