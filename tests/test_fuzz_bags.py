"""ROS 2 bag recordings bit-flipped and truncated (issue 19).

A bag is sealed when it is closed (``host.rosbag.seal``: every chunk's CRC-32 and the
summary's), so a damaged bag can no longer replay as another session: a flipped bit either
lands where replay does not read (the per-chunk message indexes, the rosbag2 metadata
record; a flip in a chunk's standard topics fails the chunk's checksum like any other) and
the bag reads back message for message as it was written, or reading it is one InputError
line naming the file.  A bag cut short reads its complete chunks, exactly, and says it is
truncated.  Bounded as ``test_hostile_inputs`` bounds every hostile input.
"""

import json
import math
import struct

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from actimap.host import cli
from actimap.host.errors import InputError
from actimap.host.messages import (CameraFrame, ImuSample, LaserScan, NodeStatus, Odometry,
                                   Tick)
from actimap.host.pipeline import Pipeline
from actimap.host.recording import encode_message, open_recording
from actimap.host.rosbag import BagRecorder
from test_hostile_inputs import FUZZ, bounded

#: Each example writes and reads a 1.6 MB bag (~20 ms).
FUZZ_BAGS = settings(FUZZ, max_examples=120)


def _session(path):
    """Three seconds of every input kind, camera frames among them: two MCAP chunks
    (rosbags closes a chunk past 1 MiB), the damage tests' bag."""
    rng = np.random.default_rng(19)
    recorder = BagRecorder(str(path), Pipeline(),
                           {"world": "test", "camera": {"width": 320, "height": 240,
                                                        "hfov_deg": 60.0}})
    for i in range(30):
        t = i / 10
        ranges = np.full(181, 2.0, np.float32)
        ranges[::7] = np.inf
        recorder.write(Odometry(t, 0.01 * i, 0.0, 0.0, v_mps=0.1))
        recorder.write(LaserScan(t + 0.01, -math.pi / 2, math.pi / 180, 1e-4, 0.1, 0.02, 5.6,
                                 ranges))
        recorder.write(ImuSample(t + 0.015, 1, "waist", (0.0, 0.0, 9.8), (0.0, 0.0, 0.1),
                                 (2e-5, 0.0, 4e-5), (0.0, 0.0, 0.5), seq=i, node_t_ms=i * 100))
        if i % 6 == 0:
            recorder.write(CameraFrame(t + 0.018, rng.integers(0, 256, (240, 320, 3),
                                                               dtype=np.uint8)))
        if i % 10 == 0:
            recorder.write(NodeStatus(t + 0.019, 1, "waist", "awake", 3900))
        recorder.write(Tick(t + 0.02))
    recorder.close()
    return path


class _Bag(tuple):
    """(path, bytes, messages as recording lines); shown by its path alone when a
    hypothesis example fails."""

    def __repr__(self):
        return f"bag({self[0]})"


@pytest.fixture(scope="module")
def bag(tmp_path_factory):
    """The sealed bag, its bytes and what it holds (each message as a recording line)."""
    path = _session(tmp_path_factory.mktemp("bag") / "session.mcap")
    return _Bag((path, path.read_bytes(), [encode_message(m) for m in open_recording(path)]))


def _records(raw, start, end):
    """``(offset, opcode, length)`` of each MCAP record in ``raw[start:end]``."""
    offset = start
    while offset < end:
        opcode, length = struct.unpack_from("<BQ", raw, offset)
        yield offset, opcode, length
        offset += 9 + length


def _chunks(raw):
    """The offsets of the chunk records (top level, after the magic)."""
    return [o for o, op, _ in _records(raw, 8, len(raw) - 37) if op == 0x06]


def test_the_bag_is_sealed_in_two_chunks(bag):
    path, raw, messages = bag
    chunks = _chunks(raw)
    assert len(chunks) == 2 and len(messages) == 128
    for offset in chunks:                     # uncompressed_crc: not rosbags' 0
        assert struct.unpack_from("<I", raw, offset + 9 + 24)[0] != 0
    assert struct.unpack_from("<I", raw, len(raw) - 12)[0] != 0   # summary_crc


def _structure(raw):
    """Byte offsets where a flip hits a record's framing, not its payload: the first bytes
    of every record at the top level and inside the chunks, and the footer."""
    starts = []
    for offset, opcode, length in _records(raw, 8, len(raw) - 37):
        starts.append(offset)
        if opcode == 0x06:
            name = struct.unpack_from("<I", raw, offset + 9 + 28)[0]
            data = offset + 9 + 32 + name + 8
            stored = struct.unpack_from("<Q", raw, data - 8)[0]
            starts += [o for o, _, _ in _records(raw, data, data + stored)]
    return starts + [len(raw) - 37]


@FUZZ_BAGS
@given(data=st.data())
def test_fuzz_bags_bit_flipped_and_truncated(bag, tmp_path, data):
    path, raw, messages = bag
    framing = _structure(raw)
    anywhere = st.integers(0, len(raw) - 1)
    near_framing = st.sampled_from(framing).flatmap(lambda o: st.integers(o, o + 40))
    damaged = bytearray(raw)
    for _ in range(data.draw(st.integers(1, 4))):
        at = min(data.draw(st.one_of(anywhere, near_framing)), len(raw) - 1)
        damaged[at] ^= 1 << data.draw(st.integers(0, 7))
    cut = data.draw(st.one_of(st.just(len(raw)), st.integers(0, len(raw) - 1)))
    target = tmp_path / "damaged.mcap"
    target.write_bytes(bytes(damaged[:cut]))
    outcome = []

    def read():
        try:
            recording = open_recording(target)
            outcome.append(([encode_message(m) for m in recording], recording.truncated))
        except InputError as err:
            outcome.append(err)
            raise
    bounded(read)
    if isinstance(outcome[0], InputError):
        assert str(outcome[0]).startswith(f"{target}: ")
        return
    got, truncated = outcome[0]
    if truncated:                             # its footer gone: the complete chunks, exactly
        assert got == messages[:len(got)]
    else:                                     # read back whole: exactly what was written
        assert cut == len(raw) and got == messages


def _cli_line(capsys, argv):
    """Exit status 2 and the one stderr line of ``actimap replay``."""
    assert cli.main([str(a) for a in argv]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    return err.strip()


def test_replay_of_a_damaged_bag_names_the_chunk_and_the_messages_lost(bag, tmp_path,
                                                                       capsys):
    """A flipped pixel in the second chunk replayed as a different session, exit 0."""
    path, raw, _ = bag
    second = _chunks(raw)[1]
    damaged = bytearray(raw)
    damaged[second + 100_000] ^= 0x10
    target = tmp_path / "flipped.mcap"
    target.write_bytes(bytes(damaged))
    end = second + 9 + struct.unpack_from("<Q", raw, second + 1)[0]
    line = _cli_line(capsys, ["replay", target, "--out", tmp_path / "out"])
    assert line == (f"actimap replay: {target}: damaged after input message 80 (t=1.815 s): "
                    f"the chunk at bytes {second}-{end} (t=1.818-2.920 s) fails "
                    "its checksum; 48 of its 128 input messages cannot be read")
    assert not (tmp_path / "out").exists()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(raw[:5000])
    assert _cli_line(capsys, ["replay", cut, "--out", tmp_path / "out"]) == (
        f"actimap replay: {cut}: not a readable ROS 2 bag (it is cut short at byte 5000, "
        "inside its first chunk); none of its messages can be read")


def test_a_bag_cut_short_replays_its_complete_chunks_and_says_so(bag, tmp_path, capsys):
    """As a torn JSON Lines recording does; a cut bag was one line, nothing replayed (and
    a killed recorder's .partial MCAP, which has no footer either, could not be read)."""
    path, raw, messages = bag
    first, second = _chunks(raw)
    kept = first + 9 + struct.unpack_from("<Q", raw, first + 1)[0]     # the first chunk's end
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(raw[:second + 5000])
    assert cli.main(["replay", str(cut), "--out", str(tmp_path / "out")]) == 0
    captured = capsys.readouterr()
    assert captured.err.splitlines()[-1] == (
        f"replay: {cut} is truncated (it is cut short at byte {second + 5000}: a bag's index "
        f"and footer come last and are gone, with whatever followed byte {kept}); replayed "
        "the 80 complete messages before it")
    summary = json.loads(captured.out)
    assert summary["truncated"] is True and summary["messages"] == 80
    assert [encode_message(m) for m in open_recording(cut)] == messages[:80]


def test_an_unsealed_bag_that_lost_a_message_says_so(bag, tmp_path, capsys):
    """A bag from before sealing (checksums 0) whose last Tick's channel id was hit:
    rosbags skips a message of a channel it does not know, and the replay went on."""
    path, raw, _ = bag
    unsealed = bytearray(raw)
    for offset in _chunks(raw):
        unsealed[offset + 9 + 24:offset + 9 + 28] = bytes(4)
    unsealed[-12:-8] = bytes(4)
    second = _chunks(raw)[1]
    name = struct.unpack_from("<I", raw, second + 9 + 28)[0]
    data = second + 9 + 32 + name + 8
    stored = struct.unpack_from("<Q", raw, data - 8)[0]
    last = [o for o, op, _ in _records(raw, data, data + stored) if op == 0x05][-1]
    unsealed[last + 9:last + 11] = struct.pack("<H", 999)     # its channel id
    target = tmp_path / "unsealed.mcap"
    target.write_bytes(bytes(unsealed))
    line = _cli_line(capsys, ["replay", target, "--out", tmp_path / "out"])
    assert line == (f"actimap replay: {target}: damaged after input message 127 (t=2.915 s): "
                    "input messages its index counts are missing from its chunks; 1 of its "
                    "128 input messages cannot be read")


@pytest.mark.parametrize("how", [[], ["--format", "ros2"]])
def test_map_of_a_damaged_bag_is_one_line(bag, tmp_path, capsys, how):
    """``actimap map BAG --format ros2`` reads any bag through rosbags' AnyReader: the
    damaged chunk's checksum error was an internal error."""
    path, raw, _ = bag
    damaged = bytearray(raw)
    damaged[_chunks(raw)[1] + 100_000] ^= 0x10
    target = tmp_path / "flipped.mcap"
    target.write_bytes(bytes(damaged))
    assert cli.main(["map", str(target), *how, "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and "internal error" not in err
    assert err.splitlines()[-1].startswith(f"actimap map: {target}: damaged after ")


def test_a_bag_image_larger_than_a_recording_may_hold_is_refused():
    """A JSON Lines recording's PNG is refused past 4096 x 4096 pixels; a bag's raw image
    was taken at any size its bytes filled.  Both formats now share one check of what a
    message may hold (here a zero-copy 50 MB view)."""
    from actimap.host.recording_header import value_problem

    image = np.broadcast_to(np.uint8(0), (4096, 4097, 3))
    assert value_problem(CameraFrame(1.0, image)) == (
        "CameraFrame.image is uint8 of shape (4096, 4097, 3), not a colour image (height x "
        "width x 3 bytes, at most 16777216 pixels)")


def test_a_bag_message_the_pipeline_would_choke_on_is_one_line(tmp_path, capsys):
    """A well-sealed bag can still hold what no recorder writes (an odometry heading of
    infinity was an internal error deep in SLAM): the check JSON Lines lines get."""
    from actimap.host.rosbag import seal

    target = tmp_path / "spin.mcap"
    recorder = BagRecorder(str(target), Pipeline(), {"world": "test"})
    recorder.write(Odometry(0.0, 0.0, 0.0, 0.0))
    recorder.write(Odometry(0.1, 0.0, 0.0, 0.123456789))    # its exact yaw: float64 bytes
    recorder.close()
    raw = target.read_bytes()
    assert raw.count(struct.pack("<d", 0.123456789)) == 1
    target.write_bytes(raw.replace(struct.pack("<d", 0.123456789), struct.pack("<d", math.inf)))
    seal(target)                        # a hostile bag, sealed as well as ours
    assert _cli_line(capsys, ["replay", target, "--out", tmp_path / "out"]) == (
        f"actimap replay: {target}: input message 2 (t=0.100 s) is damaged (Odometry.yaw is "
        "not finite)")
