"""``actimap probe DEVICE PORT``: check one device's wiring on a real robot.

Opens the port, prints the device's identity and a few live readings, exit 0; a missing
port, wrong baud or silent device is one line saying which and what to check, exit 1.
Each driver module provides ``probe(port_url, out, baudrate=None)`` raising
``host.errors.DeviceError`` with that line.
"""

import argparse
import importlib
import sys

HELP = "check a device's wiring: identity and a few live readings"

#: device -> driver module providing ``probe``.
PROBES = {
    "xbee": "actimap.host.drivers.xbee",
    "hokuyo": "actimap.host.drivers.scip",
    "create": "actimap.host.drivers.create",
    "vn100": "actimap.host.drivers.vn100",
    "camera": "actimap.host.perception.camera_probe",
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("device", choices=sorted(PROBES), help="which device")
    parser.add_argument("port", help="port URL: /dev/ttyUSB0, socket://host:port, camera index/URL")
    parser.add_argument(
        "--baud", type=int, default=None, help="baud rate (device default if absent)"
    )


def run(args: argparse.Namespace) -> int:
    module = importlib.import_module(PROBES[args.device])
    module.probe(args.port, sys.stdout, baudrate=args.baud)
    return 0
