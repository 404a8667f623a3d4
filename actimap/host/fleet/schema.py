"""The fleet's key space and message schema, version 1 (DESIGN §7, docs/fleet.md).

Every message is one UTF-8 JSON object carrying ``"schema"`` (its kind) and ``"version"``.
JSON because every consumer is ours or a person with ``z_sub`` and ``jq``: a message is
read without a schema compiler, the model a fleet publishes is the same layout as a model
file (``docs/semantic-model.md``), and the rates are a few messages per agent per minute,
so CBOR's or protobuf's smaller bytes buy nothing measurable (``actimap bench fleet``).

The parsers here are the only way a message enters the fleet's state: each either returns
a checked document or raises :class:`BadMessage` with one line saying what was wrong, which
the receiver counts and drops (a malformed or out-of-range message never reaches the
learner or the map).  Pure functions, no Zenoh.
"""

from __future__ import annotations

import json
import math
import re
from typing import Any

import numpy as np

from actimap.host.errors import InputError
from actimap.host.mapping.semantic import SemanticMap, SemanticModel

VERSION = 1
PREFIX = "actimap"
#: Where the service publishes each new model (also its queryable: latest, ``?version=N``).
MODEL_KEY = f"{PREFIX}/fleet/model"
#: What the service subscribes to: every agent's places of every home.
ALL_PLACES_KEY = f"{PREFIX}/*/*/places"
ALL_STATUS_KEY = f"{PREFIX}/*/*/status"
#: A home or agent name: one key-expression chunk, nothing Zenoh gives a meaning to.
NAME_RE = re.compile(r"^[A-Za-z0-9_.\-]{1,64}$")
#: Bounds a well-behaved agent stays far inside; beyond them a message is out of range.
MAX_PLACES = 1000
MAX_UPDATES_PER_PLACE = 10_000
MAX_POSITION_M = 1.0e4
#: Names the service and agents reserve (``actimap/fleet/...`` is the service's own).
RESERVED_HOMES = {"fleet"}


class BadMessage(ValueError):
    """A message that is not a valid version-1 document of its kind; ``str()`` says why."""


def check_name(name: str, what: str) -> str:
    """A home or agent name usable as one key chunk; InputError naming the rule."""
    if not NAME_RE.match(name or "") or (what == "home" and name in RESERVED_HOMES):
        raise InputError(
            f"--{what} {name!r}: use 1-64 letters, digits, '_', '-' or '.'"
            + (" (not 'fleet')" if what == "home" else "")
        )
    return name


def agent_key(home: str, agent: str, leaf: str) -> str:
    """``actimap/<home>/<agent>/<leaf>``, leaf one of places, status, semantic."""
    return f"{PREFIX}/{home}/{agent}/{leaf}"


def split_agent_key(key: str) -> tuple[str, str, str]:
    """(home, agent, leaf) of an agent's key; BadMessage for any other key."""
    parts = str(key).split("/")
    if (
        len(parts) != 4
        or parts[0] != PREFIX
        or parts[1] in RESERVED_HOMES
        or not all(NAME_RE.match(p) for p in parts[1:3])
    ):
        raise BadMessage(f"{key}: not an actimap/<home>/<agent>/<leaf> key")
    return parts[1], parts[2], parts[3]


def encode(document: dict[str, Any]) -> bytes:
    """A document as the bytes on the wire (compact JSON; NaN is refused, not sent)."""
    return json.dumps(document, separators=(",", ":"), allow_nan=False).encode("utf-8")


def decode(payload: bytes, kind: str) -> dict[str, Any]:
    """The JSON object of a ``kind`` message, version checked; BadMessage otherwise."""
    try:
        document = json.loads(bytes(payload).decode("utf-8"), parse_constant=_refuse_constant)
    except (UnicodeDecodeError, ValueError) as err:
        raise BadMessage(f"not JSON ({err})") from None
    if not isinstance(document, dict):
        raise BadMessage("not a JSON object")
    if document.get("schema") != kind:
        raise BadMessage(f"schema {document.get('schema')!r}, expected {kind!r}")
    if document.get("version") != VERSION:
        raise BadMessage(f"version {document.get('version')!r} (this build reads {VERSION})")
    return document


def _refuse_constant(name: str) -> float:
    raise ValueError(f"{name} is not a number")


# -- places -----------------------------------------------------------------------------


def places_message(
    home: str, agent: str, seq: int, t: float, semantic_map: SemanticMap
) -> dict[str, Any]:
    """An agent's whole current picture: every place with its posterior and *all* its
    evidence.  Each message replaces the sender's previous one, so evidence re-sent any
    number of times counts once, and a place that merged or moved is simply as now."""
    model = semantic_map.model
    return {
        "schema": "actimap.places",
        "version": VERSION,
        "home": home,
        "agent": agent,
        "seq": int(seq),
        "t": float(t),
        "activities": list(model.activities),
        "location_types": list(model.location_types),
        "places": [
            {
                "id": place.id,
                "position": [float(place.x), float(place.y)],
                "label": place.label,
                "posterior": place.belief.as_dict(),
                "location_type": place.location_type,
                "observations": place.observations,
                "evidence": [
                    {"likelihood": r["likelihood"], "location_type": r["location_type"]}
                    for r in semantic_map.evidence_records(place)
                ],
            }
            for place in semantic_map.places
        ],
    }


def parse_places(
    payload: bytes, key: str, activities: tuple[str, ...], location_types: tuple[str, ...]
) -> dict[str, Any]:
    """A checked places message from ``key``: home and agent match the key, the vocabulary
    is the service's, every number finite and in range.  Returns the document with each
    place's evidence as arrays (``likelihood`` K×A, ``location_type`` K indices, -1 = none)."""
    home, agent, leaf = split_agent_key(key)
    if leaf != "places":
        raise BadMessage(f"{key}: not a places key")
    doc = decode(payload, "actimap.places")
    if doc.get("home") != home or doc.get("agent") != agent:
        raise BadMessage(
            f"{key}: home/agent {doc.get('home')!r}/{doc.get('agent')!r} differ from the key's"
        )
    if list(doc.get("activities", ())) != list(activities):
        raise BadMessage(f"{key}: activities differ from the fleet model's")
    if list(doc.get("location_types", ())) != list(location_types):
        raise BadMessage(f"{key}: location types differ from the fleet model's")
    seq, t = doc.get("seq"), doc.get("t")
    if not (isinstance(seq, int) and not isinstance(seq, bool) and seq >= 0):
        raise BadMessage(f"{key}: seq must be a non-negative integer")
    if not _finite(t):
        raise BadMessage(f"{key}: t must be a finite number")
    places = doc.get("places")
    if not isinstance(places, list) or len(places) > MAX_PLACES:
        raise BadMessage(f"{key}: places must be a list of at most {MAX_PLACES}")
    lt_index = {name: i for i, name in enumerate(location_types)}
    checked = []
    for n, place in enumerate(places):
        where = f"{key}: places[{n}]"
        if not isinstance(place, dict) or not isinstance(place.get("id"), int):
            raise BadMessage(f"{where}: a place needs an integer id")
        position = place.get("position")
        if (
            not isinstance(position, list)
            or len(position) != 2
            or not all(_finite(v) and abs(v) <= MAX_POSITION_M for v in position)
        ):
            raise BadMessage(f"{where}: position must be [x, y] in metres")
        evidence = place.get("evidence")
        if not isinstance(evidence, list) or len(evidence) > MAX_UPDATES_PER_PLACE:
            raise BadMessage(f"{where}: evidence must be a list of updates")
        rows, lts = [], []
        for update in evidence:
            likelihood = update.get("likelihood") if isinstance(update, dict) else None
            if (
                not isinstance(likelihood, list)
                or len(likelihood) != len(activities)
                or not all(_finite(v) and 0.0 <= v <= 1.0 for v in likelihood)
                or not 0.99 <= sum(likelihood) <= 1.01
            ):
                raise BadMessage(
                    f"{where}: a likelihood must be {len(activities)} numbers "
                    "in [0, 1] summing to 1"
                )
            lt = update.get("location_type")
            if lt is not None and lt not in lt_index:
                raise BadMessage(f"{where}: unknown location type {lt!r}")
            rows.append([float(v) for v in likelihood])
            lts.append(-1 if lt is None else lt_index[lt])
        checked.append(
            {
                "id": place["id"],
                "position": [float(v) for v in position],
                "label": place.get("label"),
                "likelihood": np.array(rows, dtype=np.float64).reshape(-1, len(activities)),
                "location_type": np.array(lts, dtype=np.int64),
            }
        )
    doc["places"] = checked
    return doc


def _finite(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


# -- status -----------------------------------------------------------------------------


def status_message(
    home: str, agent: str, seq: int, t: float, status: dict[str, Any]
) -> dict[str, Any]:
    """An agent's status (the document its ``GET /status`` serves) with its fleet names."""
    return {
        "schema": "actimap.status",
        "version": VERSION,
        "home": home,
        "agent": agent,
        "seq": int(seq),
        "t": float(t),
        "status": status,
    }


# -- models -----------------------------------------------------------------------------


def model_message(
    model_version: int, model: SemanticModel, learned_from: dict[str, int], prior_name: str
) -> dict[str, Any]:
    """A fleet model: version N, the tables in the model-file layout, what it was learned
    from.  Only P(A|F) and P(LT|F) travel; P(O|A) stays each recogniser's own."""
    tables = model.to_dict()
    return {
        "schema": "actimap.model",
        "version": VERSION,
        "model_version": int(model_version),
        "prior": prior_name,
        "learned_from": dict(learned_from),
        "model": {
            key: tables[key]
            for key in (
                "version",
                "name",
                "description",
                "furniture",
                "activities",
                "location_types",
                "activity_given_furniture",
                "location_given_furniture",
            )
        },
    }


def parse_model(payload: bytes, base: SemanticModel) -> tuple[int, SemanticModel]:
    """(model_version, the agent's model with the fleet's P(A|F) and P(LT|F)) — only after
    the model-file checks pass: known keys, the base's names exactly, every column a
    distribution summing to 1, no NaN or negative entry.  BadMessage otherwise, and the
    agent keeps the model it has."""
    doc = decode(payload, "actimap.model")
    version = doc.get("model_version")
    if not (isinstance(version, int) and not isinstance(version, bool) and version >= 1):
        raise BadMessage("model_version must be an integer >= 1")
    try:
        tables = SemanticModel.from_dict(doc.get("model"), source=f"fleet model {version}")
    except InputError as err:
        raise BadMessage(str(err)) from None
    for what in ("furniture", "activities", "location_types"):
        if getattr(tables, what) != getattr(base, what):
            raise BadMessage(f"fleet model {version}: {what} differ from this agent's model")
    return version, SemanticModel(
        base.furniture,
        base.activities,
        tables.activity_given_furniture,
        tables.location_given_furniture,
        base.observation_given_activity,
        base.observations,
        base.location_types,
        base.activity_prior,
        base.footprints,
        name=f"fleet-{version}",
        description=f"fleet model {version} over {base.name}",
        observation_given_activity_by_mode=base.observation_given_activity_by_mode,
    )
