"""The canonical names of DESIGN §3, defined once for the host, the tools and the tests.

Model files, world files, configs, recordings and ``semantic.json`` all speak these names,
so a list kept in two places would let a world name furniture the semantic map cannot
label, or a config accept a body location the wire cannot carry.  ``tests/test_vocabulary``
ties each list to the shipped model and world files.

The body locations are the wire's own table (``actimap.protocol.motion.LOCATIONS``, whose
index is the location code in every motion payload): the codecs and the firmware are
MicroPython and cannot import this module, so the protocol stays their source and this
module re-exports it for everyone else.
"""

from actimap.protocol.motion import LOCATIONS

#: Furniture types a place can be labelled with.
FURNITURE_TYPES = (
    "bed",
    "bath_sink",
    "refrigerator",
    "table",
    "sofa",
    "chair",
    "shelf",
    "desk",
    "kitchen_counter",
)

#: Daily activities: what a person does at a piece of furniture.
DAILY_ACTIVITIES = (
    "lying",
    "using_sink",
    "opening_fridge",
    "eating",
    "sitting_on_sofa",
    "sitting_on_chair",
    "cooking",
    "reading",
    "using_computer",
)

#: Body activities: the paper's Fig. 8 labels plus lying.
BODY_ACTIVITIES = ("lying", "sitting", "standing", "walking", "sit_to_stand", "stand_to_sit")

#: The five location types of paper Fig. 3 (l1–l5).
LOCATION_TYPES = ("free", "wall", "corner", "between_walls", "enclosed")

__all__ = ["BODY_ACTIVITIES", "DAILY_ACTIVITIES", "FURNITURE_TYPES", "LOCATIONS", "LOCATION_TYPES"]
