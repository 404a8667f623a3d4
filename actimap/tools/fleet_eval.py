"""Issue 17's acceptance offline: learn from some homes' recorded evidence, score the rest.

A sweep with ``--out`` keeps each run's ``semantic.json``, whose places carry every
update's evidence (activity likelihood and location type, docs/fleet.md), and its
``--json`` document says which place each furniture piece was matched to.  This module
learns a fleet model from the first homes' places with no ground truth (exactly what
``actimap fleet serve`` learns from the same evidence), then re-scores the other homes'
places with the shipped model and with the fleet model — replaying each place's evidence,
as ``actimap run --model fleet`` does — and compares both against the pieces' true types,
and the learned ``P(A|F)`` against the population the homes were drawn from.
"""

from __future__ import annotations

import json
import os
from typing import Any

import numpy as np

from actimap.host.errors import InputError
from actimap.host.fleet.learn import PRIOR_STRENGTH, PlaceEvidence, learn
from actimap.host.mapping.semantic import FurnitureBelief, SemanticModel


def load_runs(sweep_json: str, out_dir: str) -> list[dict[str, Any]]:
    """Each run of a sweep document with its ``semantic.json`` places (``"semantic"``)."""
    try:
        with open(sweep_json, encoding="utf-8") as handle:
            sweep = json.load(handle)
    except (OSError, ValueError) as err:
        raise InputError(f"{sweep_json}: not a sweep --json document ({err})") from None
    runs = []
    for run in sweep.get("runs", []):
        folder = f"{os.path.splitext(run['world'])[0]}-{run['seed']}"
        path = os.path.join(out_dir, folder, "semantic.json")
        try:
            with open(path, encoding="utf-8") as handle:
                run = {**run, "semantic": json.load(handle)}
        except (OSError, ValueError) as err:
            raise InputError(f"{path}: cannot read the run's semantic map ({err})") from None
        runs.append(run)
    return runs


def place_evidence(place: dict[str, Any], model: SemanticModel) -> PlaceEvidence:
    """A ``semantic.json`` place's evidence as the learner's arrays."""
    index = {name: i for i, name in enumerate(model.location_types)}
    records = place.get("evidence", [])
    return PlaceEvidence(
        np.array([r["likelihood"] for r in records], dtype=np.float64).reshape(
            -1, len(model.activities)
        ),
        np.array(
            [-1 if r["location_type"] is None else index[r["location_type"]] for r in records],
            dtype=np.int64,
        ),
    )


def rescore(evidence: PlaceEvidence, model: SemanticModel) -> str:
    """The label a place's filter ends on under ``model``: its updates replayed from
    uniform, as :meth:`SemanticMap.rescore` does on the robot."""
    belief = FurnitureBelief(model)
    for likelihood, lt in zip(evidence.likelihood, evidence.location_type):
        belief.update_likelihood(likelihood, model.location_types[lt] if lt >= 0 else None)
    return belief.label


def population_table(habits: dict[str, dict[str, float]], model: SemanticModel) -> np.ndarray:
    """A habits population (``worldgen.HABITS[name]``) as a P(A|F) matrix over the model."""
    return np.array(
        [[habits.get(f, {}).get(a, 0.0) for f in model.furniture] for a in model.activities]
    )


def evaluate(
    runs: list[dict[str, Any]],
    train: int,
    model: SemanticModel,
    population: np.ndarray | None = None,
    prior_strength: float = PRIOR_STRENGTH,
) -> dict[str, Any]:
    """Learn from ``runs[:train]`` (no labels read), score ``runs[train:]``; the figures."""
    if not 0 < train < len(runs):
        raise InputError(f"--train must be 1..{len(runs) - 1} for {len(runs)} runs")
    learning = [place_evidence(p, model) for run in runs[:train] for p in run["semantic"]["places"]]
    learned = learn(
        learning,
        model.activity_given_furniture,
        model.location_given_furniture,
        prior_strength=prior_strength,
    )
    fleet = SemanticModel(
        model.furniture,
        model.activities,
        learned.activity_given_furniture,
        learned.location_given_furniture,
        location_types=model.location_types,
        name="fleet",
    )
    models = {"shipped": model, "fleet": fleet}
    correct = {name: 0 for name in models}
    total = replay_mismatch = 0
    for run in runs[train:]:
        places = {p["id"]: p for p in run["semantic"]["places"]}
        for piece in run["pieces"]:
            total += 1
            place = places.get(piece.get("place"))
            if place is None:
                continue
            evidence = place_evidence(place, model)
            for name, candidate in models.items():
                label = rescore(evidence, candidate)
                correct[name] += label == piece["type"]
                if name == "shipped" and label != place["label"]:
                    replay_mismatch += 1
    doc: dict[str, Any] = {
        "train_runs": train,
        "test_runs": len(runs) - train,
        "test_pieces": total,
        "learned_from_places": len(learning),
        "em_iterations": learned.iterations,
        "prior_strength": prior_strength,
        "accuracy": {name: round(c / total, 4) if total else None for name, c in correct.items()},
        "replay_mismatches": replay_mismatch,
        "activity_given_furniture": {
            f: {
                a: round(float(learned.activity_given_furniture[i, j]), 4)
                for i, a in enumerate(model.activities)
            }
            for j, f in enumerate(model.furniture)
        },
    }
    if population is not None:
        doc["population_mean_abs_diff"] = round(
            float(np.abs(learned.activity_given_furniture - population).mean()), 4
        )
        doc["shipped_mean_abs_diff"] = round(
            float(np.abs(model.activity_given_furniture - population).mean()), 4
        )
    return doc
