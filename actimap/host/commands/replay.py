"""``actimap replay LOG [--out DIR]``: rerun the pipeline on a recorded session, fast.

The recording (docs/recording.md) holds every input message in the order the live
pipeline took it, so a fresh :class:`~host.pipeline.Pipeline` fed the same messages
reaches the same state: the ``semantic.json`` written here is byte-identical to the live
run's.  A recording cut off by a crash replays up to the crash and says so: a line on
stderr and ``"truncated": true`` in the summary.  Progress goes to stderr, a one-line JSON
summary (messages, world seconds, real-time factor) to stdout.  A damaged or hostile
recording is one line naming the file and the line (docs/limits.md), exit 2.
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

        width, height, hfov_deg = _camera(camera)
        tracker = ColourTracker(camera=CameraModel(width, height, math.radians(hfov_deg)))
    return Pipeline(tracker=tracker)


def _camera(camera):
    """The header's camera (width, height, hfov_deg), checked as a robot config's is."""
    from actimap.host import config, validate

    try:
        return (config.check_camera_side(camera["width"]),
                config.check_camera_side(camera["height"]),
                config.check_hfov_deg(camera["hfov_deg"]))
    except (validate.Invalid, KeyError, TypeError) as err:
        raise ValueError(f"the header's camera must be {{width, height, hfov_deg}} "
                         f"({err})") from None


def replay(path, progress=None):
    """Feed every message of the recording at ``path`` through a fresh pipeline.

    Returns ``(pipeline, messages, seconds, truncated)``: the finished pipeline, how many
    messages it took, the CPU seconds it spent (reading the recording included), and
    whether the recording ended in a torn line.
    """
    from actimap.host.errors import InputError
    from actimap.host.mapping.grid import MapTooLarge
    from actimap.host.recording import Recording

    recording = Recording(path)
    try:
        pipeline = pipeline_for(recording.header)
    except ValueError as err:
        raise InputError(f"{path}: line 1: {err}") from None
    count = 0
    started = time.process_time()
    next_report = time.monotonic() + 1.0
    for message in recording:
        try:
            pipeline.process(message)
        except MapTooLarge as err:
            # Line 1 is the header, so message n is on line n + 1.
            raise InputError(f"{path}: line {count + 2}: {err}; the recording is damaged "
                             "there") from None
        count += 1
        if progress is not None and time.monotonic() >= next_report:
            progress(f"replay: {count} messages, t={pipeline.t:.1f}s, "
                     f"{len(pipeline.semantic_map.places)} places")
            next_report = time.monotonic() + 1.0
    pipeline.finish()
    return pipeline, count, time.process_time() - started, recording.truncated


def run(args):
    from actimap.host.agent import write_outputs
    from actimap.host.errors import InputError

    def report(line):
        print(line, file=sys.stderr, flush=True)

    pipeline, count, seconds, truncated = replay(args.log, progress=report)
    if count == 0:
        raise InputError(f"{args.log}: the recording holds no messages")
    if truncated:
        report(f"replay: {args.log} is truncated (its last line is torn: the recorder was "
               f"stopped mid-write); replayed the {count} complete messages before it")
    write_outputs(args.out, pipeline)
    span = (pipeline.t or 0.0) - (pipeline.first_t or 0.0)
    print(json.dumps({"out": os.path.abspath(args.out), "messages": count,
                      "world_s": round(span, 2), "cpu_s": round(seconds, 2),
                      "realtime_factor": round(span / seconds, 1) if seconds > 0 else None,
                      "truncated": truncated,
                      "places": [{"id": p.id, "label": p.label}
                                 for p in pipeline.semantic_map.places]}))
    return 0
