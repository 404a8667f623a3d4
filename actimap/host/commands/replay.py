"""``actimap replay LOG [--out DIR]``: rerun the pipeline on a recorded session, fast.

The recording (docs/recording.md) holds every input message in the order the live
pipeline took it, so a fresh :class:`~host.pipeline.Pipeline` fed the same messages
reaches the same state: the ``semantic.json`` written here is byte-identical to the live
run's.  A recording cut off by a crash replays up to the crash and says so: a line on
stderr and ``"truncated": true`` in the summary.  Progress goes to stderr, a one-line JSON
summary (messages, world seconds, real-time factor) to stdout.  A damaged or hostile
recording is one line naming the file and the line (docs/limits.md), exit 2; a bag cut
short replays its complete chunks and says so, as a torn recording does.

A recording is JSON Lines or a ROS 2 bag (``actimap run --record FILE.mcap``,
docs/ros2.md), told apart by its first bytes.  ``--view [PORT]`` serves the replay to
Foxglove as ``actimap run --view`` does, paced to world time (``--speed``, default 1x with
a view: a replay at full speed is over before a viewer has connected).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections.abc import Callable, Iterable
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the verb's start stays light: these are imported when it runs
    from actimap.host.pipeline import Pipeline
    from actimap.host.view import LiveView

HELP = "rerun the pipeline on a recorded session, as fast as it can, deterministically"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "log", help="a recording made with `actimap run --record FILE` (JSON Lines or a ROS 2 bag)"
    )
    parser.add_argument(
        "--out", default="actimap-replay", help="output folder (default: %(default)s)"
    )
    parser.add_argument(
        "--view",
        nargs="?",
        type=int,
        const=8765,
        default=None,
        metavar="PORT",
        help="serve a live Foxglove view on PORT (default 8765)",
    )
    parser.add_argument(
        "--bind",
        default=None,
        metavar="ADDRESS",
        help="serve the view on ADDRESS instead of 127.0.0.1",
    )
    parser.add_argument(
        "--speed",
        type=float,
        default=None,
        help="pace the replay to this many world seconds per wall second "
        "(default: as fast as it runs; 1 with --view)",
    )


def pipeline_for(header: dict[str, Any]) -> Pipeline:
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


def _camera(camera: dict[str, Any]) -> tuple[int, int, float]:
    """The header's camera (width, height, hfov_deg), checked as a robot config's is."""
    from actimap.host import config, validate

    try:
        return (
            config.check_camera_side(camera["width"]),
            config.check_camera_side(camera["height"]),
            config.check_hfov_deg(camera["hfov_deg"]),
        )
    except (validate.Invalid, KeyError, TypeError) as err:
        raise ValueError(
            f"the header's camera must be {{width, height, hfov_deg}} ({err})"
        ) from None


def replay(
    path: str,
    progress: Callable[[str], None] | None = None,
    observers_for: Callable[[Pipeline, dict[str, Any]], Iterable[Any]] | None = None,
    speed: float | None = None,
) -> tuple[Pipeline, int, float, bool]:
    """Feed every message of the recording at ``path`` through a fresh pipeline.

    ``observers_for(pipeline, header)``: the observers (``on_record(message, records)``,
    ``on_finish(records)``, as an agent's) to tell what the pipeline does, e.g. the live
    view; ``speed``: pace to this many world seconds per wall second (None: flat out).
    Returns ``(pipeline, messages, seconds, truncated)``: the finished pipeline, how many
    messages it took, the CPU seconds it spent (reading the recording included), and
    whether the recording ended in a torn line.
    """
    from actimap.host.errors import InputError
    from actimap.host.mapping.grid import MapTooLarge
    from actimap.host.recording import Recording, open_recording

    recording = open_recording(path)
    jsonl = isinstance(recording, Recording)

    def where(n: int) -> str:
        """Where message ``n`` (from 1) is: JSON Lines put it on line n + 1, after the header."""
        return f"line {n + 1}" if jsonl else f"message {n}"

    try:
        pipeline = pipeline_for(recording.header)
    except ValueError as err:
        raise InputError(f"{path}: {'line 1' if jsonl else 'header'}: {err}") from None
    observers = list(observers_for(pipeline, recording.header)) if observers_for else []
    count = 0
    started = time.process_time()
    next_report = time.monotonic() + 1.0
    paced_from: tuple[float, float] | None = None
    for message in recording:
        if speed is not None:
            if paced_from is None:
                paced_from = (message.t, time.monotonic())
            ahead = (message.t - paced_from[0]) / speed - (time.monotonic() - paced_from[1])
            if ahead > 0:
                time.sleep(ahead)
        try:
            records = pipeline.process(message)
        except MapTooLarge as err:
            raise InputError(
                f"{path}: {where(count + 1)}: {err}; the recording is damaged there"
            ) from None
        for observer in observers:
            observer.on_record(message, records)
        count += 1
        if progress is not None and time.monotonic() >= next_report:
            progress(
                f"replay: {count} messages, t={pipeline.t:.1f}s, "
                f"{len(pipeline.semantic_map.places)} places"
            )
            next_report = time.monotonic() + 1.0
    records = pipeline.finish()
    for observer in observers:
        observer.on_finish(records)
    if recording.truncated and count and progress is not None:
        progress(
            f"replay: {path} is truncated ({recording.truncation}); replayed the "
            f"{count} complete messages before it"
        )
    return pipeline, count, time.process_time() - started, recording.truncated


def run(args: argparse.Namespace) -> int:
    from actimap.host.errors import InputError
    from actimap.host.outputs import write_outputs
    from actimap.host.validate import output_folder
    from actimap.host.validate import speed as check_speed

    def report(line: str) -> None:
        print(line, file=sys.stderr, flush=True)

    check_speed(args.speed)
    output_folder(args.out, "--out")  # before the replay, not a failed write after it
    if args.view is not None and not 0 <= args.view <= 65535:
        raise InputError(f"--view port must be 0-65535, got {args.view}")
    views: list[LiveView] = []

    def observers_for(pipeline: Pipeline, header: dict[str, Any]) -> list[LiveView]:
        if args.view is None:
            return []
        from actimap.host.view import LiveView

        view = LiveView(
            pipeline, host=args.bind or "127.0.0.1", port=args.view, status=pipeline.status
        )
        views.append(view)
        report(f"view: {view.url} (Foxglove: Open connection; docs/foxglove-layout.json)")
        return [view]

    speed = args.speed if args.speed is not None else (1.0 if args.view is not None else None)
    try:
        pipeline, count, seconds, truncated = replay(
            args.log, progress=report, observers_for=observers_for, speed=speed
        )
    finally:
        for view in views:
            view.close()
    if count == 0:
        raise InputError(f"{args.log}: the recording holds no messages")
    write_outputs(args.out, pipeline)
    span = (pipeline.t or 0.0) - (pipeline.first_t or 0.0)
    print(
        json.dumps(
            {
                "out": os.path.abspath(args.out),
                "messages": count,
                "world_s": round(span, 2),
                "cpu_s": round(seconds, 2),
                "realtime_factor": round(span / seconds, 1) if seconds > 0 else None,
                "truncated": truncated,
                "places": [{"id": p.id, "label": p.label} for p in pipeline.semantic_map.places],
            }
        )
    )
    return 0
