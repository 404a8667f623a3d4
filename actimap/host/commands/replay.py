"""``actimap replay LOG [--out DIR]``: rerun the pipeline on a recorded session, fast.

The recording (docs/recording.md) holds every input message in the order the live
pipeline took it, so a fresh :class:`~host.pipeline.Pipeline` fed the same messages
reaches the same state: the ``semantic.json`` written here is byte-identical to the live
run's.  A recording cut off by a crash replays up to the crash.  Progress goes to stderr,
a one-line JSON summary (messages, world seconds, real-time factor) to stdout.
"""

import json
import os
import sys
import time

HELP = "rerun the pipeline on a recorded session, as fast as it can, deterministically"


def add_arguments(parser):
    parser.add_argument("log", help="a recording made with `actimap run --record FILE`")
    parser.add_argument("--out", default="actimap-replay", help="output folder (default: %(default)s)")


def pipeline_for(header):
    """A fresh pipeline set up as the recorded session's was (its camera model, from the
    recording's header)."""
    from actimap.host.perception.camera import CameraModel
    from actimap.host.perception.colour_tracker import ColourTracker
    from actimap.host.pipeline import Pipeline

    camera = header.get("camera")
    tracker = None
    if camera:
        import math

        tracker = ColourTracker(camera=CameraModel(camera["width"], camera["height"],
                                                   math.radians(camera["hfov_deg"])))
    return Pipeline(tracker=tracker)


def replay(path, progress=None):
    """Feed every message of the recording at ``path`` through a fresh pipeline.

    Returns ``(pipeline, messages, seconds)``: the finished pipeline, how many messages it
    took, and the CPU seconds it spent (reading the recording included).
    """
    from actimap.host.recording import Recording

    recording = Recording(path)
    pipeline = pipeline_for(recording.header)
    count = 0
    started = time.process_time()
    next_report = time.monotonic() + 1.0
    for message in recording:
        pipeline.process(message)
        count += 1
        if progress is not None and time.monotonic() >= next_report:
            progress(f"replay: {count} messages, t={pipeline.t:.1f}s, "
                     f"{len(pipeline.semantic_map.places)} places")
            next_report = time.monotonic() + 1.0
    pipeline.finish()
    return pipeline, count, time.process_time() - started


def run(args):
    from actimap.host.agent import write_outputs
    from actimap.host.errors import InputError

    if not os.path.exists(args.log):
        raise InputError(f"{args.log}: no such recording")
    pipeline, count, seconds = replay(args.log, progress=lambda line: print(
        line, file=sys.stderr, flush=True))
    if count == 0:
        raise InputError(f"{args.log}: the recording holds no messages")
    write_outputs(args.out, pipeline)
    span = (pipeline.t or 0.0) - (pipeline.first_t or 0.0)
    print(json.dumps({"out": os.path.abspath(args.out), "messages": count,
                      "world_s": round(span, 2), "cpu_s": round(seconds, 2),
                      "realtime_factor": round(span / seconds, 1) if seconds > 0 else None,
                      "places": [{"id": p.id, "label": p.label}
                                 for p in pipeline.semantic_map.places]}))
    return 0
