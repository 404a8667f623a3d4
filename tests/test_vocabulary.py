"""The canonical names (actimap.vocabulary) against every shipped file that spells them.

A model or world file is hand-written TOML; a name there that the vocabulary lacks would
load in one layer and fail (or silently never match) in another, so each shipped file is
checked here rather than trusted.
"""

from pathlib import Path

import pytest

from actimap import vocabulary
from actimap.host.mapping import semantic
from actimap.host.mapping.semantic import SemanticModel
from actimap.host.recognition.vocabulary import BODY_TO_COARSE, STATIONARY, mode_locations
from actimap.protocol import motion
from actimap.tools.emulators.person import ACTIVITY_FURNITURE, ACTIVITY_POSTURE, POSTURE_LABEL
from actimap.tools.emulators.world import WORLDS_DIR, World
from actimap.vocabulary import (BODY_ACTIVITIES, DAILY_ACTIVITIES, FURNITURE_TYPES,
                                LOCATION_TYPES, LOCATIONS)

MODEL_FILES = sorted(Path(semantic.__file__).with_name("models").glob("*.toml"))
WORLD_FILES = sorted(WORLDS_DIR.glob("*.toml"))


def test_lists_are_distinct_names():
    for names in (FURNITURE_TYPES, DAILY_ACTIVITIES, BODY_ACTIVITIES, LOCATION_TYPES, LOCATIONS):
        assert len(set(names)) == len(names) and all(isinstance(n, str) for n in names)


def test_body_locations_are_the_wire_table():
    # The location code on the wire is the index into this tuple: it must be the same object.
    assert vocabulary.LOCATIONS is motion.LOCATIONS


@pytest.mark.parametrize("path", MODEL_FILES, ids=lambda p: p.name)
def test_model_file_names_are_in_the_vocabulary(path):
    model = SemanticModel.load(str(path))
    assert set(model.furniture) <= set(FURNITURE_TYPES)
    assert set(model.activities) <= set(DAILY_ACTIVITIES)
    assert set(model.observations) <= set(DAILY_ACTIVITIES)
    assert model.location_types == LOCATION_TYPES
    for mode in model.observation_given_activity_by_mode:
        assert set(mode_locations(mode)) <= set(LOCATIONS)


def test_model_files_are_all_found():
    assert {p.name for p in MODEL_FILES} >= {"paper.toml", "household.toml"}
    assert len(WORLD_FILES) >= 4


def test_running_model_covers_the_whole_vocabulary():
    # The agent runs on the household model (paper.toml is the paper's five-type subset).
    model = SemanticModel.household()
    assert sorted(model.furniture) == sorted(FURNITURE_TYPES)
    assert sorted(model.activities) == sorted(DAILY_ACTIVITIES)
    assert model.location_types == LOCATION_TYPES


@pytest.mark.parametrize("path", WORLD_FILES, ids=lambda p: p.name)
def test_world_file_names_are_in_the_vocabulary(path):
    world = World.load(path)
    assert {f.type for f in world.furniture} <= set(FURNITURE_TYPES)
    assert {step.activity for step in world.script} <= set(DAILY_ACTIVITIES)


def test_training_world_holds_every_furniture_type():
    # Training subjects do random activities at random furniture of this world.
    world = World.load(WORLDS_DIR / "household.toml")
    assert {f.type for f in world.furniture} == set(FURNITURE_TYPES)


def test_recogniser_and_person_tables_cover_the_vocabulary():
    assert set(BODY_TO_COARSE) == set(BODY_ACTIVITIES)
    assert set(STATIONARY) <= set(BODY_ACTIVITIES)
    assert set(ACTIVITY_POSTURE) == set(DAILY_ACTIVITIES)
    assert set(ACTIVITY_FURNITURE) == set(DAILY_ACTIVITIES)
    assert set(ACTIVITY_FURNITURE.values()) <= set(FURNITURE_TYPES)
    assert set(POSTURE_LABEL.values()) <= set(BODY_ACTIVITIES)
