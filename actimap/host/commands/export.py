"""``actimap export RECORDING --ros2 OUT.mcap``: a recording as a ROS 2 bag (docs/ros2.md).

Any recording — JSON Lines from before bags existed, or a bag — is replayed through a fresh
pipeline with a :class:`~host.rosbag.BagRecorder` attached, so the bag holds what
``actimap run --record OUT.mcap`` would have written for that session: the inputs, exactly
(``actimap replay OUT.mcap`` gives the same ``semantic.json``), and what the pipeline made
of them (``/tf``'s ``map → odom``, ``/map``, ``/semantic/places``, ``/activity``).
"""

import argparse
import json
import os

HELP = "convert a recording to a ROS 2 bag (MCAP storage, ROS 2 Jazzy types)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("recording", help="a recording (`actimap run --record FILE`)")
    parser.add_argument(
        "--ros2",
        required=True,
        metavar="OUT.mcap",
        help="the bag to write (an MCAP file; never overwritten)",
    )


class _Exporter:
    """Observer writing each input, then what it produced — the agent's order."""

    def __init__(self, bag) -> None:
        self.bag = bag

    def on_record(self, message, records) -> None:
        self.bag.write(message)
        self.bag.on_record(message, records)

    def on_finish(self, records) -> None:
        self.bag.on_finish(records)


def run(args: argparse.Namespace) -> int:
    from actimap.host.commands.replay import replay
    from actimap.host.errors import InputError
    from actimap.host.rosbag import BagRecorder
    from actimap.host.validate import output_file

    if not args.ros2.endswith(".mcap"):
        raise InputError(f"--ros2 {args.ros2}: name the bag FILE.mcap (one MCAP file)")
    if os.path.exists(args.ros2):
        raise InputError(f"--ros2 {args.ros2}: exists already; a bag is never overwritten")
    output_file(args.ros2, "--ros2")  # a file or /proc in the way was an internal error
    bags = []

    def observers_for(pipeline, header):
        bag = BagRecorder(args.ros2, pipeline, header, laser_pose=pipeline.slam.config.laser_pose)
        bags.append(bag)
        return [_Exporter(bag)]

    try:
        pipeline, count, seconds, truncated = replay(args.recording, observers_for=observers_for)
    except BaseException:
        for bag in bags:  # half a session is not the recording: leave no bag
            bag.close()
            os.remove(bag.path)
        raise
    for bag in bags:
        bag.close()
    print(
        json.dumps(
            {
                "bag": os.path.abspath(args.ros2),
                "messages": count,
                "truncated": truncated,
                "cpu_s": round(seconds, 2),
            }
        )
    )
    return 0
