"""The fleet service: ``actimap fleet serve`` (docs/fleet.md).

It keeps, per agent run (home, agent, run), the latest places message — the whole picture
that agent has, so evidence re-sent any number of times counts once — learns ``P(A|F)``
and ``P(LT|F)`` from all of them by EM (:mod:`host.fleet.learn`, the prior the model it was
started with), and publishes each new model as version N+1 on ``actimap/fleet/model``.
``actimap/fleet/model`` is also a queryable (latest; ``?version=N`` that version) and
``actimap/fleet/status`` answers what ``actimap fleet status`` prints.

:class:`FleetState` is the part with no Zenoh: messages in, models out, counts, and the
``--state`` folder that lets a restarted service resume with the same model version, the
same counts and the same evidence.  :class:`FleetService` wires it to a session.
"""

from __future__ import annotations

import json
import os
import threading
from collections.abc import Sequence
from typing import Any, Callable

import numpy as np
import zenoh

from actimap.host.atomic import write_text
from actimap.host.errors import InputError
from actimap.host.fleet import schema
from actimap.host.fleet.learn import PRIOR_STRENGTH, PlaceEvidence, learn
from actimap.host.fleet.session import open_session
from actimap.host.mapping.semantic import SemanticModel

#: Wall seconds between learning passes while new evidence arrives (a pass over 100 homes
#: takes milliseconds; this only bounds how often agents re-score).
LEARN_PERIOD_S = 2.0
STATUS_KEY = f"{schema.PREFIX}/fleet/status"
#: A new model is published only when some entry moved by more than this.
MODEL_CHANGE = 1e-6


class FleetState:
    """Evidence in, versioned models out; persisted in ``state_dir`` when given."""

    def __init__(
        self,
        prior: SemanticModel,
        state_dir: str | None = None,
        prior_strength: float = PRIOR_STRENGTH,
    ) -> None:
        self.prior = prior
        self.prior_strength = prior_strength
        self.state_dir = state_dir
        #: "home/agent/run" -> {"home", "agent", "run", "seq", "t", "places": [checked]}
        self.sources: dict[str, dict[str, Any]] = {}
        self.counts = {"received": 0, "accepted": 0, "stale": 0, "malformed": 0}
        self.last_malformed: str | None = None
        self.models: list[dict[str, Any]] = []  # model messages, version 1 first
        self.statuses: dict[str, dict[str, Any]] = {}  # "home/agent" -> latest status doc
        self.dirty = False
        if state_dir is not None:
            self._load()

    # -- messages in --------------------------------------------------------------------

    def receive_places(self, key: str, payload: bytes) -> bool:
        """Take one places message; False (and counted) when malformed, stale or replayed."""
        self.counts["received"] += 1
        outcome = self._take_places(key, payload)
        self.counts[outcome] += 1
        if self.state_dir is not None:
            self._save_counts()
        return outcome == "accepted"

    def _take_places(self, key: str, payload: bytes) -> str:
        try:
            doc = schema.parse_places(
                payload, key, self.prior.activities, self.prior.location_types
            )
            run = doc.get("run", "")
            if not isinstance(run, str) or len(run) > 64:
                raise schema.BadMessage(f"{key}: run must be a short string")
        except schema.BadMessage as err:
            self.last_malformed = str(err)
            return "malformed"
        source = f"{doc['home']}/{doc['agent']}/{run}"
        held = self.sources.get(source)
        if held is not None and doc["seq"] <= held["seq"]:
            return "stale"
        self.sources[source] = {
            "home": doc["home"],
            "agent": doc["agent"],
            "run": run,
            "seq": doc["seq"],
            "t": doc["t"],
            "places": doc["places"],
        }
        self.dirty = True
        if self.state_dir is not None:
            self._save_source(source)
        return "accepted"

    def receive_status(self, key: str, payload: bytes) -> bool:
        """Keep an agent's latest status (for ``fleet status``); malformed ones counted."""
        try:
            home, agent, _ = schema.split_agent_key(key)
            doc = schema.decode(payload, "actimap.status")
        except schema.BadMessage as err:
            self.counts["malformed"] += 1
            self.last_malformed = str(err)
            return False
        self.statuses[f"{home}/{agent}"] = doc
        return True

    # -- models out ---------------------------------------------------------------------

    def learn(self) -> dict[str, Any] | None:
        """A learning pass over all evidence held; the new model message, or None when
        nothing new arrived or the tables did not move."""
        if not self.dirty:
            return None
        self.dirty = False
        places = [
            PlaceEvidence(p["likelihood"], p["location_type"])
            for source in self.sources.values()
            for p in source["places"]
        ]
        learned = learn(
            places,
            self.prior.activity_given_furniture,
            self.prior.location_given_furniture,
            self.prior_strength,
        )
        model = self.model_of(learned.activity_given_furniture, learned.location_given_furniture)
        latest = self.latest_model()
        if latest is not None:
            _, held = schema.parse_model(schema.encode(latest), self.prior)
            if (
                np.abs(held.activity_given_furniture - model.activity_given_furniture).max()
                <= MODEL_CHANGE
                and np.abs(held.location_given_furniture - model.location_given_furniture).max()
                <= MODEL_CHANGE
            ):
                return None
        message = schema.model_message(
            len(self.models) + 1, model, self.learned_from(), self.prior.name
        )
        message["seqs"] = {source: held["seq"] for source, held in self.sources.items()}
        self.models.append(message)
        if self.state_dir is not None:
            write_text(
                os.path.join(self.state_dir, "models", f"{len(self.models)}.json"),
                json.dumps(message) + "\n",
            )
        return message

    def model_of(self, p_a_f: np.ndarray, p_l_f: np.ndarray) -> SemanticModel:
        prior = self.prior
        return SemanticModel(
            prior.furniture,
            prior.activities,
            p_a_f,
            p_l_f,
            location_types=prior.location_types,
            name="fleet",
            description=f"learned by the fleet over {prior.name}",
        )

    def learned_from(self) -> dict[str, int]:
        places = [p for s in self.sources.values() for p in s["places"]]
        return {
            "homes": len({s["home"] for s in self.sources.values()}),
            "agents": len({(s["home"], s["agent"]) for s in self.sources.values()}),
            "runs": len(self.sources),
            "places": len(places),
            "observations": int(sum(len(p["likelihood"]) for p in places)),
        }

    def latest_model(self) -> dict[str, Any] | None:
        return self.models[-1] if self.models else None

    def model_for(self, parameters: str) -> dict[str, Any] | None:
        """The model a query asks for: ``version=N`` or the latest; None if there is none.
        InputError for a version that is not a positive integer."""
        fields = dict(
            part.split("=", 1)
            for part in str(parameters).replace(";", "&").split("&")
            if "=" in part
        )
        if "version" not in fields:
            return self.latest_model()
        try:
            version = int(fields["version"])
        except ValueError:
            raise InputError(f"version={fields['version']!r} is not a model version") from None
        return self.models[version - 1] if 1 <= version <= len(self.models) else None

    def status(self) -> dict[str, Any]:
        """What ``actimap fleet status`` prints: homes, agents, places, the model version
        and the learned tables beside the prior's."""
        latest = self.latest_model()
        homes: dict[str, dict[str, Any]] = {}
        for source in self.sources.values():
            home = homes.setdefault(source["home"], {"agents": {}, "places": 0})
            home["agents"][source["agent"]] = {
                "run": source["run"],
                "seq": source["seq"],
                "places": len(source["places"]),
            }
            home["places"] += len(source["places"])
        prior = self.prior.to_dict()
        return {
            "schema": "actimap.fleet_status",
            "version": schema.VERSION,
            "counts": dict(self.counts),
            "last_malformed": self.last_malformed,
            "model_version": latest["model_version"] if latest else None,
            "learned_from": latest["learned_from"] if latest else None,
            "homes": homes,
            "agents_reporting": sorted(self.statuses),
            "prior": {
                "name": self.prior.name,
                "activity_given_furniture": prior["activity_given_furniture"],
                "location_given_furniture": prior["location_given_furniture"],
            },
            "learned": (
                {
                    k: latest["model"][k]
                    for k in ("activity_given_furniture", "location_given_furniture")
                }
                if latest
                else None
            ),
        }

    # -- the --state folder ---------------------------------------------------------------

    @property
    def _folder(self) -> str:
        """The --state folder; only asked for when there is one."""
        assert self.state_dir is not None
        return self.state_dir

    def _source_path(self, source: str) -> str:
        return os.path.join(self._folder, "evidence", source.replace("/", "--") + ".json")

    def _save_source(self, source: str) -> None:
        held = self.sources[source]
        doc = {
            **held,
            "places": [
                {
                    **p,
                    "likelihood": p["likelihood"].tolist(),
                    "location_type": p["location_type"].tolist(),
                }
                for p in held["places"]
            ],
        }
        write_text(self._source_path(source), json.dumps(doc) + "\n")

    def _save_counts(self) -> None:
        write_text(
            os.path.join(self._folder, "counts.json"),
            json.dumps({"counts": self.counts, "prior": self.prior.name}) + "\n",
        )

    def _load(self) -> None:
        """Resume from ``state_dir``: counts, every agent run's evidence, every model."""
        where = self._folder
        try:
            os.makedirs(os.path.join(where, "evidence"), exist_ok=True)
            os.makedirs(os.path.join(where, "models"), exist_ok=True)
            counts_path = os.path.join(where, "counts.json")
            if os.path.exists(counts_path):
                with open(counts_path, encoding="utf-8") as handle:
                    saved = json.load(handle)
                if saved.get("prior") != self.prior.name:
                    raise InputError(
                        f"--state {where}: learned over prior "
                        f"{saved.get('prior')!r}, not {self.prior.name!r}"
                    )
                self.counts.update(
                    {k: int(v) for k, v in saved["counts"].items() if k in self.counts}
                )
            for name in sorted(os.listdir(os.path.join(where, "evidence"))):
                with open(os.path.join(where, "evidence", name), encoding="utf-8") as handle:
                    held = json.load(handle)
                held["places"] = [
                    {
                        **p,
                        "likelihood": np.array(p["likelihood"], dtype=np.float64).reshape(
                            -1, len(self.prior.activities)
                        ),
                        "location_type": np.array(p["location_type"], dtype=np.int64),
                    }
                    for p in held["places"]
                ]
                self.sources[f"{held['home']}/{held['agent']}/{held['run']}"] = held
            versions = sorted(
                int(n.split(".")[0])
                for n in os.listdir(os.path.join(where, "models"))
                if n.endswith(".json")
            )
            if versions != list(range(1, len(versions) + 1)):
                raise InputError(f"--state {where}: models/ must hold 1.json..N.json")
            for version in versions:
                with open(
                    os.path.join(where, "models", f"{version}.json"), encoding="utf-8"
                ) as handle:
                    self.models.append(json.load(handle))
        except OSError as err:
            raise InputError(f"--state {where}: cannot use it ({err.strerror or err})") from None
        except (ValueError, KeyError, TypeError) as err:
            raise InputError(f"--state {where}: not a fleet state folder ({err})") from None


class FleetService:
    """:class:`FleetState` on a Zenoh session: subscribes, learns, publishes, answers."""

    def __init__(
        self,
        state: FleetState,
        connect: Sequence[str] = (),
        listen: Sequence[str] = (),
        learn_period_s: float = LEARN_PERIOD_S,
        log: Callable[[str], None] = lambda line: None,
    ) -> None:
        self.state = state
        self.connect, self.listen = list(connect), list(listen)
        self.learn_period_s = learn_period_s
        self.log = log
        self.session: zenoh.Session | None = None
        self._lock = threading.Lock()  # Zenoh calls back on its own threads
        self._stop = threading.Event()
        self._keep: list[Any] = []
        self.publisher: zenoh.Publisher | None = None

    def start(self) -> None:
        session = self.session = open_session(
            connect=self.connect, listen=self.listen, mode="router"
        )
        self.publisher = session.declare_publisher(schema.MODEL_KEY)
        self._keep = [
            session.declare_subscriber(schema.ALL_PLACES_KEY, self._on_places),
            session.declare_subscriber(schema.ALL_STATUS_KEY, self._on_status),
            session.declare_queryable(schema.MODEL_KEY, self._on_model_query),
            session.declare_queryable(STATUS_KEY, self._on_status_query),
            self.publisher,
        ]

    def _on_places(self, sample) -> None:
        with self._lock:
            self.state.receive_places(str(sample.key_expr), sample.payload.to_bytes())

    def _on_status(self, sample) -> None:
        with self._lock:
            self.state.receive_status(str(sample.key_expr), sample.payload.to_bytes())

    def _on_model_query(self, query) -> None:
        with self._lock:
            try:
                model = self.state.model_for(str(query.parameters))
            except InputError:
                model = None
        if model is not None:
            query.reply(schema.MODEL_KEY, schema.encode(model))

    def _on_status_query(self, query) -> None:
        with self._lock:
            doc = self.state.status()
        query.reply(STATUS_KEY, schema.encode(doc))

    def learn_once(self) -> dict[str, Any] | None:
        """One learning pass; publishes the model when there is a new one."""
        with self._lock:
            message = self.state.learn()
        if message is not None:
            assert self.publisher is not None, "learn_once before start()"
            self.publisher.put(schema.encode(message))
            self.log(
                f"fleet: model {message['model_version']} from "
                f"{message['learned_from']['places']} places of "
                f"{message['learned_from']['homes']} homes"
            )
        return message

    def serve(self, until: Callable[[], bool] = lambda: False) -> None:
        """Learn every ``learn_period_s`` until :meth:`stop` or ``until()``."""
        while not self._stop.is_set() and not until():
            self.learn_once()
            self._stop.wait(self.learn_period_s)

    def stop(self) -> None:
        self._stop.set()

    def close(self) -> None:
        for entity in reversed(self._keep):
            entity.undeclare()
        self._keep = []
        if self.session is not None:
            self.session.close()
            self.session = None
