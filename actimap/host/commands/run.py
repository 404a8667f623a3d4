"""``actimap run``: the host agent, on the emulated rig (default) or a real robot (--config).

With no ``--config`` every device is emulated: the world (default: the paper's apartment),
its person and script, the robot's laser, base and camera, and three sensor nodes running
the node firmware.  By default the rig runs in **simulated time**
(``actimap.tools.simtime.rig``): one process, world time jumping from event to event, as
fast as the CPU allows, the same outcome on any machine (``--speed X`` only paces it for
watching).  ``--live`` runs the wall-clock rig instead (``actimap.tools.emulators.rig``: a
child process of emulator threads over ptys, the firmware on the real ``micropython``
binary), the check that the threaded path works.  The run ends when the script is over (or after
``--duration`` world seconds, or on Ctrl-C) and leaves ``map.pgm``, ``map.yaml``,
``map.png``, ``semantic.json`` and ``semantic.png`` in ``--out``.

With ``--config robot.toml`` (docs/robot.example.toml) the same agent opens the real
ports; it runs until ``--duration`` or Ctrl-C.
"""

import argparse
import json
import math
import os
import signal
import sys
import time
from typing import TYPE_CHECKING, Any, Callable

if TYPE_CHECKING:  # the emulated rig's world, imported only when a run uses it
    from actimap.tools.emulators.world import World

HELP = "run the host agent (emulated rig by default; --config for a real robot)"

#: The live rig's default pace: the rig and the agent together keep up with it on a busy
#: two-core machine.
LIVE_SPEED = 2.0
#: World seconds between progress lines in simulated time.
SIM_PROGRESS_PERIOD_S = 10.0
#: World seconds between output writes in simulated time.  Drawing and writing the PNGs
#: costs ~0.1 s of CPU; every 5 world seconds it was half the run's work, where live it is
#: every 5 wall seconds.  The final outputs are written at the end in every mode.
SIM_WRITE_PERIOD_S = 30.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", help="robot config TOML (default: the emulated rig)")
    parser.add_argument(
        "--world", help="world file for the emulated rig (default: the paper's apartment)"
    )
    parser.add_argument(
        "--speed",
        type=float,
        default=None,
        help="emulated rig: world seconds per wall second (default: as fast as "
        "it runs in simulated time; 2 with --live)",
    )
    parser.add_argument(
        "--live",
        action="store_true",
        help="emulated rig on the wall clock (ptys, micropython) instead of simulated time",
    )
    parser.add_argument(
        "--duration",
        type=float,
        default=None,
        help="stop after this many world seconds (default: the end of the "
        "world's script; forever on a real robot)",
    )
    parser.add_argument("--out", default="actimap-out", help="output folder (default: %(default)s)")
    parser.add_argument(
        "--seed",
        type=int,
        default=0,
        help="emulated rig: seed of the person and sensor noise (default: 0)",
    )
    parser.add_argument(
        "--loss",
        type=float,
        default=0.0,
        help="emulated rig: radio frame loss per node, 0..1 (default: 0)",
    )
    parser.add_argument(
        "--faults",
        metavar="FILE",
        help="simulated rig: inject the faults of this TOML file "
        "(docs/faults.md), seeded by --seed",
    )
    parser.add_argument(
        "--node-config",
        action="append",
        metavar="KEY=VALUE",
        help="emulated rig: a firmware setting for every node, e.g. "
        "radio_duty=0 (repeatable; docs/firmware.md)",
    )
    parser.add_argument(
        "--record",
        help="record every input message to this file, for "
        "`actimap replay`: a ROS 2 bag if it ends in .mcap "
        "(docs/ros2.md), else JSON Lines (docs/recording.md)",
    )
    parser.add_argument(
        "--view",
        nargs="?",
        type=int,
        const=8765,
        default=None,
        metavar="PORT",
        help="serve a live Foxglove view on PORT (default 8765), on 127.0.0.1 "
        "unless --bind (docs/ros2.md)",
    )
    parser.add_argument(
        "--ros2",
        nargs="?",
        const="",
        default=None,
        metavar="ENDPOINT",
        help="publish the ROS 2 topics over Zenoh as an rmw_zenoh node does, "
        "connecting to ENDPOINT (default: the local router, "
        "tcp/localhost:7447; docs/ros2.md)",
    )
    parser.add_argument(
        "--bind",
        default=None,
        metavar="ADDRESS",
        help="serve the status endpoint on ADDRESS instead of 127.0.0.1",
    )
    parser.add_argument(
        "--fleet",
        default=None,
        metavar="ENDPOINT",
        help="join the fleet at this Zenoh endpoint: publish places and "
        "status, answer semantic queries (docs/fleet.md)",
    )
    parser.add_argument(
        "--home",
        default="home",
        metavar="NAME",
        help="this home's name in the fleet's key space (default: home)",
    )
    parser.add_argument(
        "--model",
        choices=("own", "fleet"),
        default="own",
        help="fleet: use the fleet's latest model, re-scoring the places "
        "when a new one arrives (needs --fleet; default: own)",
    )
    parser.add_argument(
        "--status-port",
        type=int,
        default=None,
        help="status endpoint port (default: the config's, else any free one)",
    )
    parser.add_argument(
        "--no-advertise", action="store_true", help="do not announce the agent with zeroconf"
    )
    parser.add_argument("--quiet", action="store_true", help="no progress lines")


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def run(args: argparse.Namespace) -> int:
    from actimap.host.errors import InputError
    from actimap.host.validate import speed as check_speed

    check_speed(args.speed)
    if not 0.0 <= args.loss < 1.0:
        raise InputError(f"--loss must be in [0, 1), got {args.loss}")
    if args.view is not None and not 0 <= args.view <= 65535:
        raise InputError(f"--view port must be 0-65535, got {args.view}")
    if args.status_port is not None and not 0 <= args.status_port <= 65535:
        raise InputError(
            f"--status-port must be 0-65535 (0: any free port), got {args.status_port}"
        )
    if args.duration is not None and not (args.duration > 0 and math.isfinite(args.duration)):
        raise InputError(
            f"--duration must be a positive number of seconds, got "
            f"{args.duration} (none: until the script ends, or Ctrl-C)"
        )
    if args.config and (args.world or args.loss or args.live or args.node_config):
        raise InputError(
            "--world, --loss, --live and --node-config are for the emulated "
            "rig; drop them with --config"
        )
    from actimap.tools.emulators.rig import node_config_overrides

    node_config_overrides(args.node_config)  # checked before anything starts
    if args.fleet is not None:
        from actimap.host.fleet.schema import check_name
        from actimap.host.fleet.session import check_endpoint

        check_endpoint(args.fleet, "--fleet")
        check_name(args.home, "home")
    elif args.model == "fleet":
        raise InputError("--model fleet needs --fleet ENDPOINT")
    if args.faults and (args.config or args.live):
        raise InputError(
            "--faults is for the emulated rig in simulated time; drop it with --config or --live"
        )

    from actimap.host.validate import output_file, output_folder

    output_folder(args.out, "--out")
    if args.record:
        output_file(args.record, "--record")
    say = (
        (lambda line: None)
        if args.quiet
        else (lambda line: print(line, file=sys.stderr, flush=True))
    )
    rig = None
    if args.config:
        from actimap.host.config import load_config

        config = load_config(args.config)
        clock = time.monotonic
        t0 = clock()
    else:
        from actimap.tools.emulators.world import World

        world = World.load(args.world) if args.world else World.default()
        if not args.live:
            print(json.dumps(simulate(args, world, say)))
            return 0
        from actimap.tools.emulators.rig import EmulatedRig

        rig = EmulatedRig(
            world,
            seed=args.seed,
            speed=args.speed or LIVE_SPEED,
            loss=args.loss,
            node_config=node_config_overrides(args.node_config),
            log=say,
        )
        config = None  # the rig's endpoints, once it has started
        clock = rig.clock
        t0 = 0.0

    previous = signal.signal(signal.SIGTERM, _interrupt)
    try:
        if rig is not None:
            rig.start()
            config = rig.config
        print(json.dumps(_run_agent(args, config, clock, t0, rig, say)))
        return 0
    except KeyboardInterrupt:
        return 0
    finally:
        if rig is not None:
            rig.stop()
        signal.signal(signal.SIGTERM, previous)


def simulate(
    args: argparse.Namespace,
    world: "World",
    say: Callable[[str], None],
    on_rig: Callable[[Any], None] | None = None,
) -> dict[str, Any]:
    """The emulated rig in simulated time, the agent below as a kernel process; returns the
    run's summary (what ``actimap run`` prints; ``actimap sweep`` collects them)."""
    from actimap.host.errors import ActimapError
    from actimap.tools.simtime.faults import FaultPlan
    from actimap.tools.simtime.kernel import ORDER, SimulationError
    from actimap.tools.simtime.rig import SimulatedRig

    faults = FaultPlan.load(args.faults) if args.faults else None
    from actimap.tools.emulators.rig import node_config_overrides

    rig = SimulatedRig(
        world,
        seed=args.seed,
        loss=args.loss,
        log=say,
        faults=faults,
        node_config=node_config_overrides(args.node_config),
    )
    if on_rig is not None:  # a benchmark reads the kernel's counters afterwards
        on_rig(rig)
    done = {}

    def on_agent(agent):
        done["agent"] = agent
        rig.attach_agent(agent)

    def agent_main():
        done["status"] = _run_agent(
            args,
            rig.config,
            rig.clock,
            0.0,
            rig,
            say,
            runtime=rig.runtime.with_order(ORDER["agent"]),
            progress_period_s=SIM_PROGRESS_PERIOD_S,
            write_period_s=SIM_WRITE_PERIOD_S,
            on_agent=on_agent,
        )

    # Ctrl-C and SIGTERM only raise a flag: every process runs in this thread, and an
    # exception raised into whichever one was running would end that device's loop.  The
    # kernel checks the flag after each event; the agent then stops, drains and writes.
    interrupted = []

    def on_signal(signum, frame):
        interrupted.append(signum)

    def stop():
        if interrupted and "agent" in done and not done["agent"].stopping:
            done["agent"].stop()
        return "status" in done or (interrupted and "agent" not in done)

    previous = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        rig.start()
        if args.speed is not None:
            rig.pace(args.speed)
        rig.kernel.spawn(agent_main, "agent", ORDER["agent"])
        try:
            rig.kernel.run(stop=stop)
        except SimulationError as err:
            # a device missing at start, a bad input: the one line the driver or the
            # check wrote, as on a robot, not a wrapped internal error
            if isinstance(err.__cause__, ActimapError):
                raise err.__cause__ from None
            raise
        if "status" not in done:
            if interrupted:
                raise KeyboardInterrupt
            raise RuntimeError("simulated rig: no event left before the agent finished")
        return done["status"]
    finally:
        rig.stop()
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _run_agent(
    args,
    config,
    clock,
    t0,
    rig,
    say,
    runtime=None,
    progress_period_s=1.0,
    write_period_s=5.0,
    on_agent=None,
):
    from actimap.host import __version__
    from actimap.host.agent import Agent
    from actimap.host.control.follower import Follower
    from actimap.host.control.planner import plan_path, view_point
    from actimap.host.devices import RobotDevices
    from actimap.host.discovery import Advertiser
    from actimap.host.mapping.walls import near_wall
    from actimap.host.perception.colour_tracker import ColourTracker
    from actimap.host.pipeline import Pipeline
    from actimap.host.recording import Recorder
    from actimap.host.status_server import StatusServer
    from actimap.tools.scoring import in_mapped_space

    os.makedirs(args.out, exist_ok=True)
    holder = {}
    devices = RobotDevices(
        config, clock, lambda m: holder["agent"].post(m), log=say, runtime=runtime
    )
    # simulated time: every process runs on this thread, so the stage timers need not read
    # the thread clock (a system call per reading; see Pipeline)
    pipeline = Pipeline.from_config(
        config,
        ColourTracker(camera=devices.camera_model),
        stage_clock=time.thread_time if runtime is None else time.perf_counter,
    )
    recorder = None
    observers = []
    view = ros2 = None
    if args.view is not None:
        from actimap.host.view import LiveView

        view = LiveView(
            pipeline,
            host=args.bind or "127.0.0.1",
            port=args.view,
            status=lambda: holder["agent"].status(),
            laser_pose=pipeline.slam.config.laser_pose,
        )
        observers.append(view)
        say(f"view: {view.url} (Foxglove: Open connection; docs/foxglove-layout.json)")
    if args.ros2 is not None:
        from actimap.host.ros2_zenoh import Ros2Node

        ros2 = Ros2Node(
            pipeline,
            endpoint=args.ros2 or None,
            listen_host=args.bind or "127.0.0.1",
            laser_pose=pipeline.slam.config.laser_pose,
        )
        observers.append(ros2)
        say(
            f"ros2: node /actimap on Zenoh, connecting to {ros2.endpoint} "
            f"(ROS_DOMAIN_ID {ros2.domain_id}; docs/ros2.md)"
        )
    if args.record:
        metadata = {
            "actimap": __version__,
            "config": config.source,
            "world": (rig.world.source if rig is not None else None),
            "seed": args.seed if rig is not None else None,
            "camera": {
                "width": config.camera.width,
                "height": config.camera.height,
                "hfov_deg": config.camera.hfov_deg,
            },
        }
        if args.record.endswith(".mcap"):
            from actimap.host.rosbag import BagRecorder

            recorder = BagRecorder(
                args.record, pipeline, metadata, laser_pose=pipeline.slam.config.laser_pose
            )
            observers.append(recorder)
        else:
            recorder = Recorder(args.record, metadata=metadata)

    fleet = None
    if args.fleet is not None:
        from actimap.host.fleet.link import FleetLink

        fleet = FleetLink(
            args.fleet, args.home, config.agent.id, use_model=args.model == "fleet", log=say
        )
        observers.append(fleet)

    def extra_status():
        doc = devices.status()
        if rig is not None:
            doc.update(rig.status())
        if fleet is not None and fleet.agent is not None:
            doc["fleet"] = fleet.status()
        return doc

    follower = Follower(
        config.follower,
        planner=lambda start, goal: plan_path(pipeline.grid, start, goal),
        viewpoint=lambda start, person, tried, approach: view_point(
            pipeline.grid, start, person, tried, approach_xy=approach
        ),
        wall_at=lambda x, y: near_wall(pipeline.grid, x, y),
    )
    agent = Agent(
        pipeline,
        args.out,
        clock,
        drive=devices.drive,
        follower=follower,
        recorder=recorder,
        progress=say,
        extra_status=extra_status,
        agent_id=config.agent.id,
        runtime=runtime,
        progress_period_s=progress_period_s,
        write_period_s=write_period_s,
        observers=observers,
    )
    holder["agent"] = agent
    if on_agent is not None:
        on_agent(agent)
    host = args.bind or "127.0.0.1"
    port = args.status_port if args.status_port is not None else config.agent.status_port
    server = StatusServer(
        agent.status, args.out, host=host, port=port, allow_remote=args.bind is not None
    )
    advertiser = None
    if args.duration is not None:
        end_t = t0 + args.duration
    elif rig is not None:
        end_t = rig.end_t
    else:
        end_t = None
    try:
        if fleet is not None:
            fleet.start(agent)
        devices.start()
        server.start()
        say(f"status: {server.url}/status")
        if not args.no_advertise:
            address = host if host not in ("0.0.0.0", "") else "127.0.0.1"
            interfaces = ["127.0.0.1"] if address == "127.0.0.1" else None
            advertiser = Advertiser(
                config.agent.id, server.address[1], address=address, interfaces=interfaces
            )
            try:
                advertiser.start()
            except OSError as err:  # no multicast here: the agent runs on without it
                say(f"zeroconf: not advertised ({err})")
                advertiser = None
        agent.run(until=(lambda t: t >= end_t) if end_t is not None else None)
    except KeyboardInterrupt:
        pass  # agent.run has drained, finished and written the outputs on its way out
    finally:
        devices.stop()
        server.stop()
        if view is not None:
            view.close()
        if fleet is not None:
            fleet.close()
        if ros2 is not None:
            ros2.close()
        if advertiser is not None:
            advertiser.stop()
    summary = {
        "out": os.path.abspath(args.out),
        "places": [
            {
                "id": p.id,
                "label": p.label,
                "position": [round(p.x, 2), round(p.y, 2)],
                "location_type": p.location_type,
                "mapped": in_mapped_space(pipeline.grid, p.x, p.y),
            }
            for p in pipeline.semantic_map.places
        ],
        "counts": dict(pipeline.counts),
        "visits": {
            "placed": pipeline.counts["visits"],
            "unplaced": pipeline.visits.unplaced,
            "dropped": pipeline.visits.dropped_short,
        },
        "world_s": round(pipeline.t - t0, 3) if pipeline.t is not None else 0.0,
        "dropped": dict(agent.inbox.dropped),
        "stage_cpu_s": {k: round(v, 2) for k, v in pipeline.stage_seconds.items()},
    }
    if rig is not None:
        from actimap.host.geometry import to_frame
        from actimap.tools.calibration import track_calibration
        from actimap.tools.scoring import score_places

        summary["truth"] = score_places(
            summary["places"], rig.sim.person.steps, rig.world, rig.map_to_world
        )
        summary["truth"]["tracking"] = track_calibration(
            pipeline.tracked, lambda t: to_frame(rig.world.robot_start, *rig.sim.person.floor_xy(t))
        )
        say(
            f"emulated rig: {summary['truth']['correct']} of {summary['truth']['total']} "
            "furniture pieces labelled correctly"
        )
    return summary
