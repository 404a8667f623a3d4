"""``actimap bench fleet``: N agents publishing at their real rates to one fleet service.

The service is a real ``actimap fleet serve`` child process on a loopback port; the agents
are real :class:`~host.fleet.link.FleetLink` sessions (one Zenoh peer each) over semantic
maps that grow as a robot's do: a new observation every :data:`VISIT_PERIOD_S` (a visit
of a generated home's day: 20–45 s of activity plus the walk to the next piece) and a
status every ``link.STATUS_PERIOD_S``, the agents' phases spread evenly.  Figures per N:
messages per second reaching the fabric, the service's CPU share (its process's CPU
seconds over the wall seconds, from ``/proc``), and the latency from an observation's
publication to the arrival of the first model that includes it (the model's ``seqs``).
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time

from actimap.tools.bench import Figure

#: World seconds between a robot's place updates (one per visit; docs/fleet.md).
VISIT_PERIOD_S = 40.0
AGENT_COUNTS = (10, 100)
_ACTIVITIES = ("lying", "reading", "eating", "using_computer", "sitting_on_sofa", "cooking")


def _cpu_s(pid: int) -> float:
    """utime + stime of a process, seconds (Linux /proc)."""
    with open(f"/proc/{pid}/stat", encoding="ascii") as handle:
        fields = handle.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _one(n_agents: int, seconds: float) -> list[Figure]:
    from actimap.host.fleet import schema
    from actimap.host.fleet.link import STATUS_PERIOD_S, FleetLink, MapAgent
    from actimap.host.fleet.session import open_session
    from actimap.host.mapping.semantic import SemanticMap, SemanticModel
    from actimap.host.messages import DailyActivity, Tick

    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    service = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "actimap.host.cli",
            "fleet",
            "serve",
            "--listen",
            endpoint,
            "--learn-period",
            "1",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    links, published, arrivals = [], {}, []
    watcher = None
    try:
        assert service.stderr is not None  # stderr=PIPE
        service.stderr.readline()  # "fleet: serving on ..."
        model = SemanticModel.household()
        watcher = open_session(connect=[endpoint], mode="client")

        def on_model(sample) -> None:
            arrivals.append((time.monotonic(), json.loads(sample.payload.to_bytes())))

        subscriber = watcher.declare_subscriber(schema.MODEL_KEY, on_model)
        for i in range(n_agents):
            semantic = SemanticMap(model, location_classifier=lambda grid, x, y: "wall")
            link = FleetLink(endpoint, f"home-{i}", "robot")
            link.start(MapAgent(semantic))
            links.append(link)
        cpu0, wall0 = _cpu_s(service.pid), time.monotonic()
        # agent i's k-th visit at wall time phase_i + k * period (phases spread evenly)
        period = VISIT_PERIOD_S
        due = [(i * period / n_agents, i) for i in range(n_agents)]
        while True:
            now = time.monotonic() - wall0
            if now >= seconds:
                break
            for j, (at, i) in enumerate(due):
                link = links[i]
                if at <= now:
                    assert link.agent is not None  # started above
                    semantic = link.agent.pipeline.semantic_map
                    k = len(semantic.places)
                    label = _ACTIVITIES[(i + k) % len(_ACTIVITIES)]
                    posterior = {a: (0.95 if a == label else 0.05 / 8) for a in model.activities}
                    record = semantic.observe(
                        now,
                        float(k % 7),
                        float(k // 7),
                        DailyActivity(t=now, label=label, posterior=posterior),
                        grid=object(),
                    )
                    link.on_record(Tick(t=now), [record])
                    published[(f"home-{i}/robot/{link.run_id}", link.seq)] = time.monotonic()
                    due[j] = (at + period, i)
                else:
                    link.on_record(Tick(t=now), [])  # its status, when one is due
            time.sleep(0.01)
        time.sleep(1.5)  # the last learning pass
        wall = time.monotonic() - wall0
        cpu = _cpu_s(service.pid) - cpu0
        sent = sum(link.published for link in links)
        subscriber.undeclare()
    finally:
        for link in links:
            link.close()
        if watcher is not None:
            watcher.close()
        service.terminate()
        service.wait(timeout=10)
    latencies = []
    for (source, seq), at in published.items():
        for arrived, message in arrivals:
            if arrived >= at and message.get("seqs", {}).get(source, 0) >= seq:
                latencies.append(arrived - at)
                break
    latencies.sort()
    median = latencies[len(latencies) // 2] if latencies else float("nan")
    worst = latencies[-1] if latencies else float("nan")
    return [
        Figure(
            f"{n_agents} agents: messages published",
            sent / seconds,
            "msg/s",
            f"places every {VISIT_PERIOD_S:.0f} s + status every {STATUS_PERIOD_S:.0f} s per agent",
        ),
        Figure(
            f"{n_agents} agents: service CPU share",
            cpu / wall,
            "of a core",
            f"{cpu:.2f} s CPU over {wall:.1f} s",
        ),
        Figure(
            f"{n_agents} agents: observation -> model, median",
            median,
            "s",
            f"{len(latencies)} of {len(published)} observations seen in a model",
        ),
        Figure(f"{n_agents} agents: observation -> model, max", worst, "s"),
    ]


def measure(quick: bool = False) -> list[Figure]:
    seconds = 5.0 if quick else 60.0
    figures = []
    for n_agents in AGENT_COUNTS[:1] if quick else AGENT_COUNTS:
        figures += _one(n_agents, seconds)
    return figures
