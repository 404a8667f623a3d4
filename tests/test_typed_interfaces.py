"""Typed interfaces (issue 14): the modules of actimap/host and actimap/tools listed here
annotate every public function and method (each parameter and the return), so mypy
checks their bodies and their callers; a module leaves the list only by a decision, and
joins it once typed.  The rest of host/ and tools/ is not typed yet — host/control,
host/perception's wearer, legs and camera probe, host/commands/run.py, and the xbee, line,
board and rig emulators — and mypy reads it as it is.  Static: ast only, no imports.

What is left: ``python -c "import ast, pathlib, tests.test_typed_interfaces as t;
print(sum(len(t._untyped(ast.parse(p.read_text()))) for d in ('host', 'tools')
for p in (t.PACKAGE / d).rglob('*.py')))"`` (from the repository root)."""

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "actimap"

TYPED = (
    "host/agent.py", "host/atomic.py", "host/cli.py", "host/commands/discover.py",
    "host/commands/export.py", "host/commands/map.py", "host/commands/probe.py",
    "host/commands/replay.py", "host/commands/run.py", "host/config.py",
    "host/control/follower.py", "host/control/planner.py", "host/devices.py", "host/discovery.py",
    "host/drivers/camera.py", "host/drivers/create.py", "host/drivers/driver.py",
    "host/drivers/mjpeg.py", "host/drivers/port.py", "host/drivers/scip.py",
    "host/drivers/scip_connect.py", "host/drivers/vn100.py", "host/drivers/xbee.py",
    "host/errors.py", "host/fleet/learn.py", "host/fleet/link.py", "host/fleet/schema.py",
    "host/fleet/service.py", "host/fleet/session.py", "host/geometry.py", "host/mapping/grid.py",
    "host/mapping/location_type.py", "host/mapping/logs.py", "host/mapping/semantic.py",
    "host/mapping/semantic_io.py", "host/mapping/slam.py", "host/mapping/visits.py",
    "host/mapping/walls.py", "host/messages.py", "host/outputs.py", "host/perception/camera.py",
    "host/perception/camera_probe.py", "host/perception/colour_tracker.py",
    "host/perception/legs.py", "host/perception/person_tracker.py", "host/perception/wearer.py",
    "host/pipeline.py", "host/recognition/body.py", "host/recognition/daily.py",
    "host/recognition/features.py", "host/recognition/frames.py", "host/recognition/gesture.py",
    "host/recognition/hmm.py", "host/recognition/mlp.py", "host/recognition/modelfile.py",
    "host/recognition/recognizer.py", "host/recognition/viterbi.py",
    "host/recognition/vocabulary.py", "host/recognition/vq.py", "host/recording.py",
    "host/recording_header.py", "host/ros2_zenoh.py", "host/rosbag.py", "host/runtime.py",
    "host/signals.py", "host/status_server.py", "host/tuning.py", "host/validate.py",
    "host/view.py", "tools/bench/drivers.py", "tools/bench/emulate.py", "tools/bench/firmware.py",
    "tools/bench/fleet.py", "tools/bench/pipeline.py", "tools/bench/protocol.py",
    "tools/bench/recognition.py", "tools/bench/sim.py", "tools/bench/slam.py",
    "tools/calibration.py", "tools/datasets.py", "tools/emulators/adxl362.py",
    "tools/emulators/board.py", "tools/emulators/camera.py", "tools/emulators/cli.py",
    "tools/emulators/clock.py", "tools/emulators/create.py", "tools/emulators/energy.py",
    "tools/emulators/feed.py", "tools/emulators/gestures.py", "tools/emulators/hokuyo.py",
    "tools/emulators/line.py", "tools/emulators/motion.py", "tools/emulators/node.py",
    "tools/emulators/person.py", "tools/emulators/process.py", "tools/emulators/pty_link.py",
    "tools/emulators/rig.py", "tools/emulators/robot.py", "tools/emulators/sim.py",
    "tools/emulators/vn100.py", "tools/emulators/world.py", "tools/emulators/xbee.py",
    "tools/evaluate.py", "tools/firmware_wake.py", "tools/flash.py", "tools/fleet_cli.py",
    "tools/fleet_eval.py", "tools/paper.py", "tools/power.py", "tools/power_measured.py",
    "tools/recognition_data.py", "tools/recognition_plot.py", "tools/scoring.py",
    "tools/simtime/board.py", "tools/simtime/faults.py", "tools/simtime/firmware_loader.py",
    "tools/simtime/kernel.py", "tools/simtime/line.py", "tools/simtime/node.py",
    "tools/simtime/protocol_sim.py", "tools/simtime/rig.py", "tools/slam_drive.py",
    "tools/sweep.py", "tools/train.py", "tools/world_cli.py", "tools/worldgen.py",
)


def _untyped(tree):
    """Names of the public functions and methods that lack an annotation."""
    missing = []

    def visit(body, prefix):
        for node in body:
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                if node.name.startswith("_") and node.name != "__init__":
                    continue
                args = node.args
                params = [a for a in args.posonlyargs + args.args + args.kwonlyargs
                          if a.arg not in ("self", "cls")]
                params += [a for a in (args.vararg, args.kwarg) if a is not None]
                if node.returns is None or any(a.annotation is None for a in params):
                    missing.append(prefix + node.name)
            elif isinstance(node, ast.ClassDef) and not node.name.startswith("_"):
                visit(node.body, node.name + ".")

    visit(tree.body, "")
    return missing


@pytest.mark.parametrize("module", TYPED)
def test_every_public_function_of_a_typed_module_is_annotated(module):
    tree = ast.parse((PACKAGE / module).read_text(encoding="utf-8"))
    assert _untyped(tree) == [], f"actimap/{module}: annotate these or drop it from TYPED"


def test_the_check_sees_a_missing_annotation():
    tree = ast.parse("def f(x: int) -> int: ...\ndef g(x) -> int: ...\n"
                     "class C:\n    def m(self, *args: int): ...\n    def _p(self, y): ...\n")
    assert _untyped(tree) == ["g", "C.m"]
