"""``actimap bench``: the project's performance figures, measured on real pipelines.

Each area is a module ``tools.bench.<area>`` with a function ``measure(quick=False)``
returning a list of :class:`Figure`.  Figures are rates and ratios measured now, on this
machine, from real code over real or recorded data; nothing here is a stored result.
``--quick`` shortens the runs (used by the test that checks each area still works).
"""

import argparse
import importlib
import time
from dataclasses import dataclass

HELP = "print the project's performance figures (rates and ratios, measured now)"

AREAS = (
    "protocol",
    "emulate",
    "firmware",
    "drivers",
    "recognition",
    "slam",
    "pipeline",
    "sim",
    "fleet",
)


@dataclass(frozen=True)
class Figure:
    """One measured figure: what, how much, in which unit, and an optional note."""

    name: str
    value: float
    unit: str
    note: str = ""

    def line(self) -> str:
        note = f"  ({self.note})" if self.note else ""
        return f"  {self.name:<48} {self.value:>12.4g} {self.unit}{note}"


def rate(count: float, seconds: float) -> float:
    """Events per second, guarding the zero-duration case of a very fast run."""
    return count / seconds if seconds > 0 else float("inf")


class Stopwatch:
    """Wall-clock seconds spent in a ``with`` block (process CPU time in ``cpu``)."""

    def __enter__(self):
        self._t0 = time.perf_counter()
        self._c0 = time.process_time()
        return self

    def __exit__(self, *exc: object) -> None:
        self.seconds = time.perf_counter() - self._t0
        self.cpu = time.process_time() - self._c0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("area", nargs="*", choices=AREAS, help="areas to measure (default: all)")
    parser.add_argument("--quick", action="store_true", help="short runs, rough figures")
    parser.add_argument(
        "--view",
        action="store_true",
        help="pipeline: also the live Foxglove view's cost, one client subscribed to every topic",
    )
    parser.add_argument(
        "--ros2",
        action="store_true",
        help="pipeline: also the ROS 2 node's cost, one Zenoh peer subscribed to every topic",
    )


def _measure(area, quick, watch=None):
    module = importlib.import_module(f"actimap.tools.bench.{area}")
    if watch:
        return module.measure(quick=quick, **watch)
    return module.measure(quick=quick)


def run(args: argparse.Namespace) -> int:
    areas = args.area or AREAS
    for area in areas:
        try:
            watch = {"view": args.view, "ros2": args.ros2} if area == "pipeline" else None
            figures = _measure(area, args.quick, watch)
        except ModuleNotFoundError as err:
            if err.name == f"actimap.tools.bench.{area}":
                print(f"{area}: not built yet")
                continue
            raise
        print(f"{area}:")
        for fig in figures:
            print(fig.line())
    return 0
