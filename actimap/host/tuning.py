"""A stage's tuning as data: each field's default and the values robot.toml may give it.

Every stage of the pipeline (SLAM, the follower, the person tracker, the recogniser, the
semantic map) takes one frozen dataclass of its tuning, and a robot config may set any
field of it in the stage's table (``[slam]``, ``[follower]``, ...; ``actimap.host.config``).
A field declared with :func:`tunable` or :func:`choice` carries its limits beside its
default, so the number, the range a config is checked against (docs/limits.md) and the
code that uses it are written once, in the stage's own module.  The type of a value comes
from the field's annotation: ``bool``, ``int``, ``float``, ``str`` or a tuple of floats.
"""

from dataclasses import field
from typing import TypeVar

T = TypeVar("T")

#: metadata key of a numeric field's inclusive ``(low, high)`` (a tuple's: of each element)
RANGE = "range"
#: metadata key of a text field's allowed values
CHOICES = "choices"


def tunable(default: T, low: float, high: float) -> T:
    """A numeric field (or tuple of numbers) defaulting to ``default``, settable in
    ``[low, high]``; the limits are the values that still make physical sense, wide enough
    for any robot the stage could drive, narrow enough to catch a unit mistake."""
    return field(default=default, metadata={RANGE: (low, high)})


def choice(default: str, *options: str) -> str:
    """A text field defaulting to ``default``, settable to one of ``options``."""
    if default not in options:
        raise ValueError(f"default {default!r} is not one of {options}")
    return field(default=default, metadata={CHOICES: options})
