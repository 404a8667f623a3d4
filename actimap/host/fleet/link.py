"""An agent's side of the fleet: ``actimap run --fleet ENDPOINT [--home NAME] [--model fleet]``.

The link is an agent observer (``Agent(observers=...)``): after each message the pipeline
handled it publishes, on ``actimap/<home>/<agent>/…`` (docs/fleet.md),

- ``places`` — whenever a place changed: every place with its posterior and all its
  evidence (a whole picture each time, so the service counts evidence once however often
  it arrives, and a lost message is repaired by the next one);
- ``status`` — every :data:`STATUS_PERIOD_S` of message time: the agent's status document;

and it answers the queryable ``semantic`` with the current ``semantic.json``.  With
``use_model`` it follows ``actimap/fleet/model``: the latest model is fetched at start and
every new version is taken when it arrives; a model is checked
(:func:`schema.parse_model`) before the map is re-scored with it (exactly, from the kept
evidence: :meth:`SemanticMap.rescore`), under the agent's lock, on the pipeline thread.

The fleet is optional to the robot: an endpoint that cannot be reached leaves the agent
running as without it, and its status says so (``fleet.connected: false``); models that fail
the checks are counted in ``fleet.models_refused`` and never used.
"""

from __future__ import annotations

import json
import threading
import uuid
from typing import Any, Callable, Protocol

import zenoh

from actimap.host.fleet import schema
from actimap.host.fleet.session import connected, open_session
from actimap.host.mapping import semantic_io
from actimap.host.mapping.semantic import SemanticModel
from actimap.host.messages import InputMessage, PlaceBelief, Record

#: Message-time seconds between status messages (an agent's status changes slowly).
STATUS_PERIOD_S = 5.0
#: Wall seconds the start-up fetch of the latest model may take (an absent service
#: answers nothing; the agent starts with its own model then).
FETCH_TIMEOUT_S = 2.0


class ServedAgent(Protocol):
    """What a :class:`FleetLink` uses of the agent it serves."""

    @property
    def pipeline(self) -> Any: ...

    def status(self) -> dict[str, Any]: ...

    def locked(self, call: Callable[..., Any], *args: Any) -> Any: ...


class MapAgent:
    """The least a :class:`FleetLink` serves: a semantic map with no robot around it, for
    many simulated homes in one process (``actimap bench fleet``) and the link's tests.

    It has the three things the link uses of :class:`~actimap.host.agent.Agent`: the
    pipeline's ``semantic_map`` and message time ``t``, ``status()``, and ``locked``."""

    def __init__(self, semantic_map: Any) -> None:
        self.pipeline = _MapPipeline(semantic_map)
        self._lock = threading.Lock()

    def status(self) -> dict[str, Any]:
        return {"places": len(self.pipeline.semantic_map.places)}

    def locked(self, call: Callable[..., Any], *args: Any) -> Any:
        with self._lock:
            return call(*args)


class _MapPipeline:
    def __init__(self, semantic_map: Any) -> None:
        self.semantic_map = semantic_map
        self.t = 0.0


class FleetLink:
    """Publishes one agent's places and status, answers ``semantic``, follows the model.

    ``agent`` is the :class:`~host.agent.Agent` (its pipeline, status and lock); call
    :meth:`start` before the run and :meth:`close` after it.
    """

    def __init__(
        self,
        endpoint: str,
        home: str,
        agent_name: str,
        use_model: bool = False,
        log: Callable[[str], None] = lambda line: None,
    ) -> None:
        self.endpoint = endpoint
        self.home = schema.check_name(home, "home")
        self.agent_name = schema.check_name(agent_name, "agent")
        self.use_model = use_model
        self.log = log
        self.run_id = uuid.uuid4().hex[:12]  # a restarted agent is new evidence
        self.agent: ServedAgent | None = None
        self.base_model: SemanticModel | None = None
        self.session: zenoh.Session | None = None
        self.seq = 0
        self.published = 0
        self.publish_errors = 0
        self.model_version: int | None = None
        self.models_refused = 0
        self.last_refusal: str | None = None
        self._next_status_t: float | None = None
        self._pending_model: bytes | None = None  # set by Zenoh's thread, taken by ours
        self._semantic = b"{}"
        self._lock = threading.Lock()
        self._keep: list[Any] = []  # declared entities live as long as we do

    # -- lifecycle ----------------------------------------------------------------------

    def start(self, agent: ServedAgent) -> None:
        """Open the session, declare the queryable, fetch and apply the latest model."""
        self.agent = agent
        #: the agent's own model: its P(O|A) and names stay under every fleet model
        self.base_model = agent.pipeline.semantic_map.model
        session = self.session = open_session(connect=[self.endpoint])
        self._keep.append(
            session.declare_queryable(
                schema.agent_key(self.home, self.agent_name, "semantic"), self._on_semantic_query
            )
        )
        if self.use_model:
            self._keep.append(session.declare_subscriber(schema.MODEL_KEY, self._on_model))
            for reply in session.get(schema.MODEL_KEY, timeout=FETCH_TIMEOUT_S):
                if reply.ok is not None:
                    self._offer(reply.ok.payload.to_bytes())
            self._take_model()
        self._refresh_semantic()
        self.log(
            f"fleet: {self.endpoint} as {self.home}/{self.agent_name} "
            f"({'connected' if connected(session) else 'not reachable yet'})"
        )

    def close(self) -> None:
        for entity in reversed(self._keep):
            entity.undeclare()
        self._keep.clear()
        if self.session is not None:
            self.session.close()
            self.session = None

    @property
    def _served(self) -> ServedAgent:
        """The agent :meth:`start` was given: every observer call comes after it."""
        if self.agent is None:
            raise RuntimeError("FleetLink.start(agent) comes before the run")
        return self.agent

    # -- agent observer -----------------------------------------------------------------

    def on_record(self, message: InputMessage, records: list[Record]) -> None:
        self._take_model()
        if any(isinstance(r, PlaceBelief) for r in records):
            self._publish_places(message.t)
        if message.t is not None and (
            self._next_status_t is None or message.t >= self._next_status_t
        ):
            self._next_status_t = message.t + STATUS_PERIOD_S
            self._put(
                "status",
                schema.status_message(
                    self.home, self.agent_name, self.seq, message.t, self._served.status()
                ),
            )

    def on_finish(self, records: list[Record]) -> None:
        self._publish_places(self._served.pipeline.t or 0.0)

    # -- what is published --------------------------------------------------------------

    def _publish_places(self, t: float) -> None:
        self.seq += 1
        semantic_map = self._served.pipeline.semantic_map
        doc = schema.places_message(self.home, self.agent_name, self.seq, t, semantic_map)
        doc["run"] = self.run_id
        self._put("places", doc)
        self._refresh_semantic()

    def _refresh_semantic(self) -> None:
        self._semantic = json.dumps(
            semantic_io.to_document(self._served.pipeline.semantic_map)
        ).encode("utf-8")

    def _put(self, leaf: str, doc: dict[str, Any]) -> None:
        try:
            assert self.session is not None, "put before start()"
            self.session.put(schema.agent_key(self.home, self.agent_name, leaf), schema.encode(doc))
            self.published += 1
        except Exception:  # noqa: BLE001 - a fabric that refuses a put must not stop the robot
            self.publish_errors += 1

    def _on_semantic_query(self, query) -> None:
        query.reply(query.key_expr, self._semantic)

    # -- the fleet model ----------------------------------------------------------------

    def _on_model(self, sample) -> None:
        self._offer(sample.payload.to_bytes())

    def _offer(self, payload: bytes) -> None:
        with self._lock:
            self._pending_model = payload

    def _take_model(self) -> None:
        """Apply the model that arrived last, if it is new and passes the checks."""
        with self._lock:
            payload, self._pending_model = self._pending_model, None
        if payload is None or not self.use_model:
            return
        semantic_map = self._served.pipeline.semantic_map
        assert self.base_model is not None  # start() took it from the agent
        try:
            version, model = schema.parse_model(payload, self.base_model)
        except schema.BadMessage as err:
            self.models_refused += 1
            self.last_refusal = str(err)
            return
        if self.model_version is not None and version <= self.model_version:
            return
        self._served.locked(semantic_map.rescore, model)
        self.model_version = version
        self._refresh_semantic()
        self.log(f"fleet: model {version} in use; places re-scored")

    def status(self) -> dict[str, Any]:
        """The ``fleet`` part of the agent's status document."""
        return {
            "endpoint": self.endpoint,
            "home": self.home,
            "agent": self.agent_name,
            "connected": self.session is not None and connected(self.session),
            "published": self.published,
            "publish_errors": self.publish_errors,
            "model": "fleet" if self.use_model else "own",
            "model_version": self.model_version,
            "models_refused": self.models_refused,
            "last_refusal": self.last_refusal,
        }
