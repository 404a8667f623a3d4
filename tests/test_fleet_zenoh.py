"""The fleet over real Zenoh sessions on loopback (peer mode, multicast scouting off, a
pinned free port): an agent's link publishes its places, the service learns and publishes a
versioned model, the agent re-scores with it; faults are counted and survived."""

import json
import socket
import time

import pytest

from actimap.host.cli import main
from actimap.host.fleet import schema
from actimap.host.fleet.link import FleetLink, MapAgent
from actimap.host.fleet.service import STATUS_KEY, FleetService, FleetState
from actimap.host.fleet.session import open_session
from actimap.host.mapping.semantic import SemanticMap, SemanticModel
from actimap.host.messages import DailyActivity


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait(condition, timeout_s=5.0):
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.02)
    return True


def _home(model, places=((("reading", "reading", "lying"), (1.0, 2.0)),)):
    """A semantic map of places (activities done there, position); by default one where
    someone read twice, then lay down: a shelf to the shipped model."""
    semantic = SemanticMap(model, location_classifier=lambda grid, x, y: "wall")
    records, t = [], 0.0
    for labels, (x, y) in places:
        for label in labels:
            posterior = {a: (0.96 if a == label else 0.005) for a in model.activities}
            records.append(semantic.observe(t, x, y, DailyActivity(
                t=t, label=label, posterior=posterior), grid=object()))
            t += 40.0
    return semantic, records


#: Homes where people read in bed: a bed (lay down, read) and a shelf (read).
BED_AND_SHELF = ((("lying", "reading"), (1.0, 2.0)), (("reading", "reading"), (4.0, 1.0)))


class _Message:
    def __init__(self, t):
        self.t = t


@pytest.fixture(scope="module")
def household():
    return SemanticModel.household()


@pytest.fixture
def service(tmp_path, household):
    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    state = FleetState(household, str(tmp_path / "state"))
    service = FleetService(state, listen=[endpoint])
    service.start()
    yield service, endpoint
    service.close()


def test_agents_publish_the_service_learns_and_agents_rescore(service, household, capsys):
    service, endpoint = service
    links = []
    try:
        for n in range(10):   # homes where people read in bed
            semantic, records = _home(household, () if n == 0 else BED_AND_SHELF)
            if n == 0:
                semantic, records = _home(household)
            link = FleetLink(endpoint, f"flat-{n}", "robot", use_model=(n == 0))
            link.start(MapAgent(semantic))
            links.append(link)
            assert _wait(lambda: link.status()["connected"])
            link.on_record(_Message(80.0), records)
            link.on_record(_Message(81.0), records)        # the same places, re-sent
        assert _wait(lambda: service.state.counts["accepted"] == 20)
        assert service.state.counts["stale"] == 0           # a re-send has a new seq...
        assert service.state.learned_from()["observations"] == 3 + 9 * 4   # ...counted once
        message = service.learn_once()
        assert message["model_version"] == 1
        first = links[0]
        assert links[0].agent.pipeline.semantic_map.places[0].label == "shelf"
        # the new version reaches the agent that follows the fleet model at its next record
        assert _wait(lambda: first._pending_model is not None)
        first.on_record(_Message(82.0), [])
        assert first.model_version == 1
        assert first.agent.pipeline.semantic_map.places[0].label == "bed"
        assert links[1].model_version is None           # --model own: not followed
        # queryables: semantic.json of one agent, model by version, status of the service
        session = open_session(connect=[endpoint], mode="client")
        try:
            semantic = [json.loads(r.ok.payload.to_bytes()) for r in session.get(
                schema.agent_key("flat-0", "robot", "semantic"), timeout=3.0) if r.ok]
            assert semantic[0]["places"][0]["label"] == "bed"
            models = [json.loads(r.ok.payload.to_bytes()) for r in session.get(
                schema.MODEL_KEY + "?version=1", timeout=3.0) if r.ok]
            assert models[0]["model_version"] == 1
            assert not [r for r in session.get(schema.MODEL_KEY + "?version=9", timeout=1.0)
                        if r.ok]
            status = [json.loads(r.ok.payload.to_bytes())
                      for r in session.get(STATUS_KEY, timeout=3.0) if r.ok][0]
            assert status["model_version"] == 1 and len(status["homes"]) == 10
            capsys.readouterr()
            assert main(["fleet", "status", "--connect", endpoint]) == 0
            printed = capsys.readouterr().out
            assert printed.startswith("model version 1; messages 20 (accepted 20")
            assert "  home flat-3: 1 agents, 2 places" in printed
            assert "  bed              reading 0.54 (0.08), lying 0.38 (0.55)" in printed
            # malformed and out-of-range messages are counted and ignored
            session.put("actimap/flat-9/robot/places", b"{not json")
            session.put("actimap/flat-9/robot/places", json.dumps(
                {"schema": "actimap.places", "version": 1, "home": "flat-9", "agent": "robot",
                 "seq": 1, "t": 0.0, "activities": ["lying"], "places": []}).encode())
            assert _wait(lambda: service.state.counts["malformed"] == 2)
            # a model that is not a probability model is never loaded
            bad = dict(models[0], model_version=2)
            bad["model"] = dict(bad["model"], activity_given_furniture={
                **bad["model"]["activity_given_furniture"], "bed": {"lying": 2.0}})
            session.put(schema.MODEL_KEY, json.dumps(bad).encode())
            assert _wait(lambda: first._pending_model is not None)
            first.on_record(_Message(83.0), [])
            assert first.models_refused == 1 and first.model_version == 1
        finally:
            session.close()
    finally:
        for link in links:
            link.close()


def test_a_restarted_service_resumes_with_the_same_version_and_counts(tmp_path, household):
    state = FleetState(household, str(tmp_path))
    semantic, _ = _home(household)
    payload = schema.encode({**schema.places_message("flat-1", "robot", 1, 80.0, semantic),
                             "run": "r1"})
    key = schema.agent_key("flat-1", "robot", "places")
    assert state.receive_places(key, payload)
    assert not state.receive_places(key, payload)            # re-sent: stale
    assert state.learn()["model_version"] == 1
    again = FleetState(household, str(tmp_path))
    assert again.counts == state.counts == {"received": 2, "accepted": 1, "stale": 1,
                                            "malformed": 0}
    assert again.latest_model() == state.latest_model()
    assert again.learned_from() == state.learned_from()
    assert again.learn() is None                             # nothing new: no new version
    assert not again.receive_places(key, payload)            # still counted once


def test_an_unreachable_fleet_leaves_the_agent_running_and_says_so(household):
    semantic, records = _home(household)
    link = FleetLink(f"tcp/127.0.0.1:{_free_port()}", "flat-1", "robot", use_model=True)
    try:
        link.start(MapAgent(semantic))
        link.on_record(_Message(80.0), records)
        status = link.status()
        assert status["connected"] is False and status["model_version"] is None
        assert semantic.places[0].label == "shelf"            # its own model, unchanged
    finally:
        link.close()


@pytest.mark.parametrize("argv, says", [
    (["run", "--fleet", "localhost"], "--fleet 'localhost': expected a Zenoh endpoint"),
    (["run", "--model", "fleet"], "--model fleet needs --fleet"),
    (["run", "--fleet", "tcp/127.0.0.1:7447", "--home", "a/b"], "--home 'a/b'"),
    (["fleet", "serve", "--listen", "tcp/127.0.0.1:99999"], "--listen"),
])
def test_bad_fleet_options_are_one_line_and_exit_2(capsys, argv, says):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert says in err and len(err.strip().splitlines()) == 1


def test_sweep_fleet_makes_each_run_an_agent_of_the_fleet(monkeypatch, tmp_path):
    from actimap.host.commands import run as run_command
    from actimap.tools import sweep
    from actimap.tools.emulators.world import DEFAULT_WORLD

    seen = []

    def simulate(args, world, say):
        seen.append((args.fleet, args.home, args.model))
        return {"truth": {"correct": 1, "total": 1, "pieces": []}, "world_s": 1.0,
                "visits": {}}

    monkeypatch.setattr(run_command, "simulate", simulate)
    sweep._one_run(sweep.RunTask(str(DEFAULT_WORLD), 3, 0.0, None,
                                 str(tmp_path / "apartment-3"), "tcp/127.0.0.1:7447"))
    assert seen == [("tcp/127.0.0.1:7447", "apartment-3", "own")]


def test_a_simulated_run_publishes_to_the_fleet(service, tmp_path, capsys):
    """The real agent in simulated time (30 world seconds: before its first place), wired
    by run: it starts with the fleet's model 1, its status reaches the service every 5 s
    and says so, and its places message at the end arrives under its home."""
    service, endpoint = service
    semantic, _ = _home(service.state.prior, BED_AND_SHELF)
    service.state.receive_places(schema.agent_key("other", "robot", "places"), schema.encode(
        {**schema.places_message("other", "robot", 1, 80.0, semantic), "run": "r"}))
    assert service.learn_once()["model_version"] == 1
    out = tmp_path / "out"
    assert main(["run", "--duration", "30", "--out", str(out), "--quiet", "--no-advertise",
                 "--fleet", endpoint, "--home", "flat", "--model", "fleet"]) == 0
    assert _wait(lambda: service.state.counts["accepted"] >= 2)
    source = next(s for s in service.state.sources.values() if s["home"] == "flat")
    assert source["seq"] >= 1
    (key, status), = service.state.statuses.items()
    assert key.startswith("flat/") and status["seq"] >= 0
    assert status["status"]["fleet"]["connected"] is True
    assert status["status"]["fleet"]["model_version"] == 1
    assert json.loads((out / "semantic.json").read_text())["model"]["name"] == "fleet-1"


def test_fleet_status_without_a_service_is_one_line(capsys):
    assert main(["fleet", "status", "--connect", f"tcp/127.0.0.1:{_free_port()}"]) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith("actimap fleet: no fleet service answered at tcp/127.0.0.1:")
    assert len(err.splitlines()) == 1
