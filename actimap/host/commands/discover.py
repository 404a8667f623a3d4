"""``actimap discover``: list the actimap agents advertising on the network."""

import json

HELP = "list actimap agents found by zeroconf"


def add_arguments(parser):
    parser.add_argument("--timeout", type=float, default=2.0, help="seconds to browse (default 2)")
    parser.add_argument("--interface", action="append", default=None,
                        help="only this interface address (repeatable; default all)")
    parser.add_argument("--json", action="store_true", help="one JSON array on stdout")


def run(args):
    from actimap.host.discovery import discover

    agents = discover(args.timeout, interfaces=args.interface)
    if args.json:
        print(json.dumps(agents))
        return 0
    if not agents:
        print("no actimap agents found")
        return 0
    for agent in agents:
        print(f"{agent['id']:<20} {agent['address']}:{agent['port']:<6} actimap {agent['version']}"
              f"  http://{agent['address']}:{agent['port']}/status")
    return 0
