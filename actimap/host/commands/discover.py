"""``actimap discover``: list the actimap agents advertising on the network."""

import argparse
import ipaddress
import json

HELP = "list actimap agents found by zeroconf"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--timeout", type=float, default=2.0, help="seconds to browse (default 2)")
    parser.add_argument(
        "--interface",
        action="append",
        default=None,
        help="only this interface address (repeatable; default all)",
    )
    parser.add_argument("--json", action="store_true", help="one JSON array on stdout")


#: The longest browse (s): an answer takes milliseconds on a LAN.
MAX_TIMEOUT_S = 600.0


def run(args: argparse.Namespace) -> int:
    from actimap.host.discovery import discover
    from actimap.host.errors import InputError

    if not 0 < args.timeout <= MAX_TIMEOUT_S:  # NaN too
        raise InputError(f"--timeout must be > 0 and <= {MAX_TIMEOUT_S:g} s, got {args.timeout}")
    for address in args.interface or ():
        try:
            ipaddress.ip_address(address)
        except ValueError:
            raise InputError(f"--interface {address!r} is not an IP address") from None
    try:
        agents = discover(args.timeout, interfaces=args.interface)
    except OSError as err:  # an address no interface here has
        where = ", ".join(args.interface or ["every interface"])
        raise InputError(
            f"cannot browse on {where} ({err.strerror or err}); name an address "
            "of this machine with --interface"
        ) from None
    if args.json:
        print(json.dumps(agents))
        return 0
    if not agents:
        print("no actimap agents found")
        return 0
    for agent in agents:
        print(
            f"{agent['id']:<20} {agent['address']}:{agent['port']:<6} actimap {agent['version']}"
            f"  http://{agent['address']}:{agent['port']}/status"
        )
    return 0
