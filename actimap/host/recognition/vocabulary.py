"""The names the recogniser speaks, canonical across model files and records (DESIGN §3).

Body activities are the paper's Fig. 8 labels plus lying; the coarse classes are what the
per-sensor networks of §4.2.1 tell apart; the gestures are the right-hand motions that make
the hand-bound daily activities recognisable (§4.2.2, experiment 2).
"""

BODY_ACTIVITIES = ("lying", "sitting", "standing", "walking", "sit_to_stand", "stand_to_sit")

#: Coarse classes of the first (neural network) stage, paper §4.2.1.
COARSE_CLASSES = ("zero_displacement", "transitional", "strong_displacement")

#: Which coarse class each body activity belongs to.
BODY_TO_COARSE = {
    "lying": "zero_displacement", "sitting": "zero_displacement",
    "standing": "zero_displacement", "walking": "strong_displacement",
    "sit_to_stand": "transitional", "stand_to_sit": "transitional",
}

#: Body activities during which the person stays at one place (daily activities happen).
STATIONARY = ("lying", "sitting", "standing")

DAILY_ACTIVITIES = ("lying", "using_sink", "opening_fridge", "eating", "sitting_on_sofa",
                    "sitting_on_chair", "cooking", "reading", "using_computer")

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

#: Body locations of the three nodes, and the default node id of each (DESIGN §5).
LOCATIONS = ("waist", "thigh", "hand")
DEFAULT_NODE_LOCATIONS = {1: "waist", 2: "thigh", 3: "hand"}

#: The body-worn nodes the body stage reads (the hand node only feeds gestures and daily).
BODY_LOCATIONS = ("waist", "thigh")


def mode_name(locations) -> str:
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
