"""What the agent takes from the recogniser (one observation per activity bout), on the
world scripts the semantic map is tested with: a person (``Person(world, seed)``) follows
each step of apartment, experiment 1 and experiment 2 while the waist, thigh and hand
nodes stream at 20 Hz — and go to sleep after 10 s of stillness, leaving only the host
clock's ``advance`` ticks.  The last DailyActivity emitted inside each step's
[t_start, t_end] must name the step's activity, with a posterior that is not certain of a
wrong label.  (Seeds 0..2 here to stay fast; the report gives the 10-seed figure.)"""

import numpy as np
import pytest

from actimap.tools.emulators.world import WORLDS_DIR
from actimap.tools.evaluate import evaluate_worlds

WORLDS = [WORLDS_DIR / f"{name}.toml" for name in ("apartment", "experiment1", "experiment2")]


@pytest.fixture(scope="module")
def rows():
    return evaluate_worlds(WORLDS, seeds=range(3), sleep=True)


def test_every_step_is_observed(rows):
    assert len(rows) == 3 * 19
    assert all(r["emissions"] > 0 for r in rows), [r for r in rows if not r["emissions"]]


def test_last_emission_of_each_step_names_its_activity(rows):
    correct = np.mean([r["label"] == r["activity"] for r in rows])
    assert correct >= 0.97
    # What the agent uses: the last emission of the bout (same t_start) that record is in.
    assert np.mean([r["bout_label"] == r["activity"] for r in rows]) >= 0.95


def test_posteriors_are_calibrated_not_certain(rows):
    for r in rows:
        assert r["p_label"] < 1.0 - 1e-6, r        # never claims certainty
        if r["label"] != r["activity"]:
            assert r["p_label"] < 0.999, r
    # Right answers are confident: a floor does not swamp the evidence.
    assert np.mean([r["p_true"] for r in rows if r["label"] == r["activity"]]) > 0.9
