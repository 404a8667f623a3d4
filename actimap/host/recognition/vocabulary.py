"""The recogniser's own names, built on the canonical lists of ``actimap.vocabulary``.

The activities and body locations every layer shares live in ``actimap.vocabulary``; what
stays here only the recogniser needs: the coarse classes the per-sensor networks of §4.2.1
tell apart, the gestures (the right-hand motions that make the hand-bound daily activities
recognisable, §4.2.2, experiment 2), which nodes feed the body stage, and the names of the
recognition modes (which nodes delivered a decision).
"""

from collections.abc import Collection

from actimap.vocabulary import LOCATIONS

#: Coarse classes of the first (neural network) stage, paper §4.2.1.
COARSE_CLASSES = ("zero_displacement", "transitional", "strong_displacement")

#: Which coarse class each body activity belongs to.
BODY_TO_COARSE = {
    "lying": "zero_displacement",
    "sitting": "zero_displacement",
    "standing": "zero_displacement",
    "walking": "strong_displacement",
    "sit_to_stand": "transitional",
    "stand_to_sit": "transitional",
}

#: Body activities during which the person stays at one place (daily activities happen).
STATIONARY = ("lying", "sitting", "standing")

#: The hand gesture that characterises each hand-bound daily activity.
ACTIVITY_GESTURE = {
    "eating": "hand_to_mouth",
    "using_sink": "washing_hands",
    "opening_fridge": "opening_door",
    "cooking": "stirring",
    "reading": "page_turning",
    "using_computer": "typing",
}
GESTURES = tuple(ACTIVITY_GESTURE.values())

#: The default node id of each body location (DESIGN §5).
DEFAULT_NODE_LOCATIONS = {1: "waist", 2: "thigh", 3: "hand"}

#: The body-worn nodes the body stage reads (the hand node only feeds gestures and daily).
BODY_LOCATIONS = ("waist", "thigh")


def mode_name(locations: Collection[str]) -> str:
    """A recognition mode's name: the nodes whose samples a decision used, in ``LOCATIONS``
    order joined by ``+`` ("waist+thigh+hand", "waist", ...), or "none"."""
    return "+".join(loc for loc in LOCATIONS if loc in locations) or "none"


def mode_locations(name: str) -> tuple:
    """The nodes of a mode name (``mode_name``'s inverse); ValueError on an unknown node."""
    if name == "none":
        return ()
    locations = tuple(name.split("+"))
    unknown = set(locations) - set(LOCATIONS)
    if unknown or len(set(locations)) != len(locations):
        raise ValueError(f"mode {name!r}: nodes must be distinct ones of {', '.join(LOCATIONS)}")
    return tuple(loc for loc in LOCATIONS if loc in locations)


#: The mode with every node delivering: what the models were first built for.
FULL_MODE = mode_name(LOCATIONS)
