"""ROS 2 bags: ``actimap run --record FILE.mcap`` and ``actimap export RECORDING --ros2 OUT``
read back with ``rosbags``' own reader (``AnyReader``, types from the definitions stored in
the bag, not actimap's): every message deserialises, counts equal the recording's, ranges
equal the recorded ranges, the last OccupancyGrid is ``map.pgm`` under the ROS convention,
and ``actimap replay`` of either bag gives the run's ``semantic.json``."""

import collections
import json
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from PIL import Image
from rosbags.highlevel import AnyReader

from actimap.host.cli import main
from actimap.host.recording import Recording, open_recording

DURATION_S = "30"


def _run(out, record):
    proc = subprocess.run(
        [sys.executable, "-m", "actimap.host.cli", "run", "--duration", DURATION_S,
         "--out", str(out), "--record", str(record), "--no-advertise", "--quiet"],
        capture_output=True, text=True, timeout=240)
    assert proc.returncode == 0, proc.stderr[-3000:]


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    """One seed, two runs: one recording a bag, one JSON Lines (then exported)."""
    folder = tmp_path_factory.mktemp("bag")
    _run(folder / "bag-run", folder / "run.mcap")
    _run(folder / "jsonl-run", folder / "run.jsonl")
    assert main(["export", str(folder / "run.jsonl"), "--ros2", str(folder / "export.mcap")]) == 0
    return folder


def _read_bag(path):
    """Every message of the bag, deserialised with the bag's own definitions."""
    topics = collections.defaultdict(list)
    with AnyReader([Path(path)]) as reader:
        for connection, _, raw in reader.messages():
            topics[connection.topic].append(reader.deserialize(raw, connection.msgtype))
    return topics


def _ros_grid(out):
    """map.pgm's cells as nav_msgs/OccupancyGrid data: 0 free, 100 occupied, -1 unknown,
    row 0 at the origin (the PGM's bottom row)."""
    with Image.open(out / "map.pgm") as pgm:
        pixels = np.flipud(np.asarray(pgm))
    cells = np.full(pixels.shape, -1, np.int8)
    cells[pixels == 254] = 0
    cells[pixels == 0] = 100
    return cells


@pytest.mark.parametrize("bag", ["run.mcap", "export.mcap"])
def test_bag_reads_back_with_rosbags(session, bag):
    topics = _read_bag(session / bag)
    recorded = collections.Counter(type(m).__name__ for m in Recording(session / "run.jsonl"))
    assert len(topics["/scan"]) == len(topics["/actimap/input/scan"]) == recorded["LaserScan"]
    assert len(topics["/odom"]) == len(topics["/actimap/input/odom"]) == recorded["Odometry"]
    assert (len(topics["/camera/image_raw"]) == len(topics["/camera/image/compressed"])
            == len(topics["/actimap/input/frame"]) == recorded["CameraFrame"])
    assert (sum(len(topics[f"/imu/{loc}"]) for loc in ("waist", "thigh", "hand"))
            == len(topics["/actimap/input/imu"]) == recorded["ImuSample"])
    assert len(topics["/actimap/input/node_status"]) == recorded["NodeStatus"]
    assert len(topics["/actimap/input/tick"]) == recorded["Tick"]
    assert len(topics["/tf_static"]) == 1 and topics["/activity"]

    scans = [m for m in Recording(session / "run.jsonl") if type(m).__name__ == "LaserScan"]
    for scan, ros, exact in zip(scans, topics["/scan"], topics["/actimap/input/scan"]):
        assert np.array_equal(exact.ranges, scan.ranges, equal_nan=True)
        assert np.array_equal(ros.ranges, scan.ranges.astype(np.float32), equal_nan=True)
        assert ros.header.frame_id == "laser"
        assert ros.header.stamp.sec + ros.header.stamp.nanosec * 1e-9 == pytest.approx(scan.t)

    grid = topics["/map"][-1]
    meta = yaml.safe_load((session / "bag-run" / "map.yaml").read_text())
    assert grid.header.frame_id == "map"
    assert grid.info.resolution == pytest.approx(meta["resolution"])
    assert [grid.info.origin.position.x, grid.info.origin.position.y] == \
        pytest.approx(meta["origin"][:2])
    cells = grid.data.reshape(grid.info.height, grid.info.width)
    assert np.array_equal(cells, _ros_grid(session / "bag-run"))

    markers = topics["/semantic/places"][-1].markers
    texts = [m.text for m in markers if m.ns == "labels"]
    places = json.loads((session / "bag-run" / "semantic.json").read_text())["places"]
    assert len(texts) == len(places) and markers[0].action == 3     # DELETEALL first
    assert all(t.startswith(p["label"] + " p=") for t, p in zip(texts, places))


@pytest.mark.parametrize("bag", ["run.mcap", "export.mcap"])
def test_replay_of_a_bag_gives_the_runs_semantic_json(session, bag, tmp_path):
    assert main(["replay", str(session / bag), "--out", str(tmp_path)]) == 0
    run = (session / "bag-run" / "semantic.json").read_bytes()
    assert (session / "jsonl-run" / "semantic.json").read_bytes() == run   # one seed, one run
    assert (tmp_path / "semantic.json").read_bytes() == run
    assert (tmp_path / "map.pgm").read_bytes() == (session / "bag-run" / "map.pgm").read_bytes()


def test_a_bag_holds_the_messages_of_the_jsonl_recording_exactly(session):
    from actimap.host.recording import encode_message

    jsonl = [encode_message(m) for m in Recording(session / "run.jsonl")]
    assert [encode_message(m) for m in open_recording(session / "export.mcap")] == jsonl


def test_bags_are_never_overwritten_and_strangers_are_one_line(session, tmp_path, capsys):
    assert main(["export", str(session / "run.jsonl"), "--ros2",
                 str(session / "export.mcap")]) == 2
    assert "never overwritten" in capsys.readouterr().err
    stranger = tmp_path / "other.mcap"
    with AnyReader([session / "run.mcap"]) as reader:     # a ROS 2 bag without our header
        from rosbags.rosbag2 import StoragePlugin, Writer
        from rosbags.typesys import Stores, get_typestore

        store = get_typestore(Stores.ROS2_JAZZY)
        scans = [c for c in reader.connections if c.topic == "/scan"]
        with Writer(tmp_path / "other", version=9, storage_plugin=StoragePlugin.MCAP) as out:
            conn = out.add_connection("/scan", "sensor_msgs/msg/LaserScan", typestore=store)
            for _, t, raw in reader.messages(connections=scans):
                out.write(conn, t, raw)
    (tmp_path / "other" / "other.mcap").rename(stranger)
    assert main(["replay", str(stranger), "--out", str(tmp_path / "o")]) == 2
    assert "not an actimap recording" in capsys.readouterr().err


def _map(capsys, *argv):
    assert main(["map", *map(str, argv)]) == 0, capsys.readouterr().err
    capsys.readouterr()


def _cells(folder):
    with Image.open(folder / "map.pgm") as pgm:
        return np.asarray(pgm)


def test_actimap_map_gives_one_map_for_a_recording_and_its_export(session, tmp_path, capsys):
    _map(capsys, session / "run.jsonl", "--out", tmp_path / "jsonl")
    _map(capsys, session / "export.mcap", "--out", tmp_path / "bag")
    assert (tmp_path / "bag" / "map.pgm").read_bytes() == \
        (tmp_path / "jsonl" / "map.pgm").read_bytes()


def _stranger_bag(source, path):
    """Someone else's recording of the same drive: SQLite storage (rosbag2's default), the
    scan on /robot/laser in frame base_laser, odometry only as tf odom -> base_footprint,
    the laser's mounting on /tf_static."""
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    T = store.types
    with AnyReader([source]) as reader, Writer(path, version=8) as out:
        scan_out = out.add_connection("/robot/laser", "sensor_msgs/msg/LaserScan",
                                      typestore=store)
        tf_out = out.add_connection("/tf", "tf2_msgs/msg/TFMessage", typestore=store)
        static_out = out.add_connection("/tf_static", "tf2_msgs/msg/TFMessage",
                                        typestore=store, offered_qos_profiles=[])
        wanted = [c for c in reader.connections if c.topic in ("/scan", "/tf", "/tf_static")]
        for connection, t, raw in reader.messages(connections=wanted):
            msg = reader.deserialize(raw, connection.msgtype)
            if connection.topic == "/scan":
                msg.header.frame_id = "base_laser"
                out.write(scan_out, t, store.serialize_cdr(msg, connection.msgtype))
                continue
            for transform in msg.transforms:
                transform.header.frame_id = transform.header.frame_id.replace(
                    "base_link", "base_footprint")
                transform.child_frame_id = {"base_link": "base_footprint",
                                            "laser": "base_laser"}.get(
                    transform.child_frame_id, transform.child_frame_id)
            target = static_out if connection.topic == "/tf_static" else tf_out
            out.write(target, t, store.serialize_cdr(
                T["tf2_msgs/msg/TFMessage"](transforms=msg.transforms), connection.msgtype))


def test_actimap_map_reads_any_ros2_bag(session, tmp_path, capsys):
    # The standard topics of the export: /scan and /odom.
    _map(capsys, session / "export.mcap", "--format", "ros2", "--out", tmp_path / "odom")
    # The same drive as someone else records it: no /odom, so odometry from tf.
    stranger = tmp_path / "stranger"
    _stranger_bag(session / "export.mcap", stranger)
    _map(capsys, stranger, "--scan-topic", "/robot/laser", "--base-frame", "base_footprint",
         "--out", tmp_path / "tf")
    assert (tmp_path / "tf" / "map.pgm").read_bytes() == \
        (tmp_path / "odom" / "map.pgm").read_bytes()
    # float32 ranges and quaternion headings against the recording's float64: the same
    # map but for a handful of cells.
    _map(capsys, session / "export.mcap", "--out", tmp_path / "exact")
    ros, exact = _cells(tmp_path / "odom"), _cells(tmp_path / "exact")
    assert ros.shape == exact.shape and (ros == exact).mean() > 0.999


def test_actimap_map_names_what_a_bag_lacks(session, tmp_path, capsys):
    assert main(["map", str(session / "export.mcap"), "--format", "ros2",
                 "--scan-topic", "/base_scan", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "LaserScan topics: /scan" in err
    assert main(["map", str(session / "export.mcap"), "--format", "ros2", "--odom-topic",
                 "/none", "--tf-topic", "/none", "--out", str(tmp_path)]) == 2
    assert "no odometry" in capsys.readouterr().err
    assert main(["map", str(tmp_path / "missing.mcap"), "--format", "ros2"]) == 2
    assert "no such bag" in capsys.readouterr().err


def test_motion_samples_and_odometry_are_read_from_their_cdr_as_rosbags_reads_them(tmp_path):
    """Nine input messages in ten are motion samples or odometry, and the bag reader takes
    them straight from their CDR: what it reads is what rosbags' deserialiser reads, and
    anything not laid out exactly as the recorder writes it is turned down (None), left to
    rosbags to decode or to name as damage.  The sealed bag's chunks are walked without
    rosbags' reader, to the same messages."""
    from rosbags.rosbag2 import Reader

    from actimap.host.messages import ImuSample, Odometry
    from actimap.host.pipeline import Pipeline
    from actimap.host.rosbag import (BagRecorder, BagRecording, _sealed_messages,
                                     imusample_cdr, odometry_cdr, typestore)

    written = [ImuSample(t=0.05 * i + 1e-9, node_id=i + 1, location=location,
                         accel_mps2=(0.1 * i, -9.81, 1e-300), gyro_rps=(-0.0, 0.5, 1.5),
                         mag_t=(2e-5, -3e-5, 4.5e-5), attitude_rad=(0.1, -0.2, 3.14),
                         seq=65535 - i, node_t_ms=2 ** 40 + i, accel_only=bool(i % 2))
               for i, location in enumerate(("waist", "thigh", "hand"))]   # 3 paddings
    written += [Odometry(t=0.2 + 0.01 * i, x=1.5, y=-2.25, yaw=-3.0, v_mps=0.3 * i,
                         w_rps=-0.1, bumped=bool(i)) for i in range(2)]
    path = tmp_path / "few.mcap"
    with BagRecorder(str(path), Pipeline(), {"world": "test"}) as recorder:
        for message in written:
            recorder.write(message)
    assert list(BagRecording(str(path))) == written

    store = typestore()
    direct = {"actimap_msgs/msg/ImuSample": (imusample_cdr, BagRecording._imusample),
              "actimap_msgs/msg/Odometry": (odometry_cdr, BagRecording._odometry)}
    reader = Reader(path)
    reader.open()
    everything = [(c.topic, c.msgtype, raw) for c, _, raw in reader.messages()]
    # A bag actimap sealed is walked chunk by chunk, not through rosbags' reader: the same
    # messages in the same order.
    assert [(c.topic, c.msgtype, bytes(raw)) for c, _, raw in
            _sealed_messages(str(path), reader.connections)] == everything
    reader.close()
    raws = [(msgtype, raw) for _, msgtype, raw in everything if msgtype in direct]
    assert len(raws) == len(written)
    for msgtype, raw in raws:
        read, by_rosbags = direct[msgtype]
        assert read(raw) == by_rosbags(store.deserialize_cdr(raw, msgtype))
        assert read(memoryview(raw)) == read(raw)          # as the sealed walk hands it
        for damaged in (raw[:-1], raw + bytes(8), b"\x00\x00" + raw[2:], raw[:3]):
            assert read(damaged) is None
    imu = raws[0][1]                    # "waist": its length at 16, its NUL at 25
    assert imusample_cdr(imu[:25] + b"x" + imu[26:]) is None
    assert imusample_cdr(imu[:20] + b"\xff" + imu[21:]) is None      # not UTF-8
    assert imusample_cdr(imu[:16] + struct.pack("<I", 2) + imu[20:]) is None


def test_the_standard_topics_packed_from_templates_are_the_bytes_rosbags_writes():
    """Motion samples, odometry, transforms and scans (nine messages in ten on the standard
    topics) are packed into CDR templates, not built as rosbags objects: every byte is
    what rosbags' serialiser writes for the message built from its ROS 2 Jazzy type."""
    import math

    from actimap.host.messages import ImuSample, LaserScan, Odometry
    from actimap.host.pipeline import Pipeline
    from actimap.host.rosbag import RosTopics, typestore

    store = typestore()
    T = store.types
    topics = RosTopics(Pipeline(), store, laser_pose=(0.12, -0.03, 0.25))

    def stamp(t):
        sec = math.floor(t)
        return T["builtin_interfaces/msg/Time"](sec=sec, nanosec=round((t - sec) * 1e9))

    def header(t, frame):
        return T["std_msgs/msg/Header"](stamp=stamp(t), frame_id=frame)

    def vector(x=0.0, y=0.0, z=0.0):
        return T["geometry_msgs/msg/Vector3"](x=x, y=y, z=z)

    def quaternion(roll, pitch, yaw):
        cr, sr = math.cos(roll / 2), math.sin(roll / 2)
        cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
        cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
        return T["geometry_msgs/msg/Quaternion"](
            x=sr * cp * cy - cr * sp * sy, y=cr * sp * cy + sr * cp * sy,
            z=cr * cp * sy - sr * sp * cy, w=cr * cp * cy + sr * sp * sy)

    def tf(t, frames):
        return T["tf2_msgs/msg/TFMessage"](transforms=[T["geometry_msgs/msg/TransformStamped"](
            header=header(t, parent), child_frame_id=child,
            transform=T["geometry_msgs/msg/Transform"](translation=vector(x, y),
                                                       rotation=quaternion(0, 0, yaw)))
            for parent, child, x, y, yaw in frames])

    def expect(topic, msg):
        return bytes(store.serialize_cdr(msg, {"/tf_static": "tf2_msgs/msg/TFMessage"}.get(
            topic, msg.__msgtype__)))

    packed = list(topics.static(0.0))
    built = [("/tf_static", tf(0.0, [("base_link", "laser", 0.12, -0.03, 0.25),
                                     ("base_link", "camera_link", 0.0, 0.0, 0.0)]))]
    for i, location in enumerate(("waist", "thigh", "hand")):
        sample = ImuSample(t=12.345678901 + i, node_id=i, location=location,
                           accel_mps2=(0.5, -9.8, 1e-3 * i), gyro_rps=(0.1, -0.2, 0.3),
                           mag_t=(1e-5, 2e-5, 3e-5), attitude_rad=(0.1 * i, -0.2, 3.0),
                           accel_only=i == 1)
        packed += topics.inputs(sample)
        absent = np.array([-1.0 if sample.accel_only else 0.0] + [0.0] * 8)
        built.append((f"/imu/{location}", T["sensor_msgs/msg/Imu"](
            header=header(sample.t, f"imu_{location}"),
            orientation=quaternion(*sample.attitude_rad),
            orientation_covariance=absent, angular_velocity=vector(0.1, -0.2, 0.3),
            angular_velocity_covariance=absent, linear_acceleration=vector(*sample.accel_mps2),
            linear_acceleration_covariance=np.zeros(9))))
    odom = Odometry(t=7.5, x=1.25, y=-0.5, yaw=-2.0, v_mps=0.3, w_rps=-0.4)
    packed += topics.inputs(odom)
    built += [("/odom", T["nav_msgs/msg/Odometry"](
        header=header(7.5, "odom"), child_frame_id="base_link",
        pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](x=1.25, y=-0.5, z=0.0),
            orientation=quaternion(0, 0, -2.0)), covariance=np.zeros(36)),
        twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=T["geometry_msgs/msg/Twist"](
            linear=vector(0.3), angular=vector(z=-0.4)), covariance=np.zeros(36)))),
        ("/tf", tf(7.5, [("odom", "base_link", 1.25, -0.5, -2.0)]))]
    for ranges in (np.array([0.5, np.inf, np.nan, 5.6]), np.linspace(0.02, 4.0, 682, dtype="<f4")):
        scan = LaserScan(t=3.999999999, angle_min=-2.08, angle_increment=0.006136,
                         time_increment=1e-4, scan_time=0.1, range_min=0.02, range_max=5.6,
                         ranges=ranges)
        packed += topics.inputs(scan)
        built.append(("/scan", T["sensor_msgs/msg/LaserScan"](
            header=header(scan.t, "laser"), angle_min=-2.08,
            angle_max=-2.08 + 0.006136 * (len(ranges) - 1), angle_increment=0.006136,
            time_increment=1e-4, scan_time=0.1, range_min=0.02, range_max=5.6,
            ranges=ranges.astype(np.float32), intensities=np.zeros(0, np.float32))))
    assert [(topic, bytes(cdr)) for topic, _, cdr in packed] == \
        [(topic, expect(topic, msg)) for topic, msg in built]
