"""Run the shared protocol vectors (vectors.json) and print every result as one JSON object.

The same file runs under CPython and under MicroPython (so it uses only what both have:
``json``, ``binascii``, no f-strings with format specs).  ``tests/test_protocol_vectors.py``
runs it under both interpreters and compares the outputs with each other, with the
manual/Digi values under each case's ``expect`` and with ``expected.json``.

``python tests/protocol_vectors/run_vectors.py --write-expected`` rewrites expected.json
from CPython's results: do that only when the wire format changes on purpose.
"""

import binascii
import json
import sys
from array import array

try:
    from protocol import motion, vn100, xbee  # MicroPython: the codecs as on the node
except ImportError:
    from actimap.protocol import motion, vn100, xbee


def hexs(data):
    return binascii.hexlify(bytes(data)).decode()


def unhex(text):
    return binascii.unhexlify(text.replace(" ", ""))


def arg(value):
    """JSON value -> call argument: ``"hex:..."`` strings become bytes."""
    if isinstance(value, str) and value.startswith("hex:"):
        return unhex(value[4:])
    return value


def plain(value):
    """A result value in JSON-able form: bytes -> hex, tuples/arrays -> lists."""
    if isinstance(value, (bytes, bytearray)):
        return hexs(value)
    if isinstance(value, (tuple, list, array)):
        return [plain(v) for v in value]
    if isinstance(value, dict):
        return dict((k, plain(v)) for k, v in value.items())
    return value


def error_name(call):
    """Run ``call``; return None, or the class name of the exception it raised."""
    try:
        call()
    except Exception as err:  # the vectors say which class is expected
        return type(err).__name__
    return None


def frame_fields(frame):
    out = {"frame_type": frame.frame_type}
    for name, value in zip(frame.FIELDS, frame.fields()):
        out[name] = plain(value)
    return out


def reader_result(escaped, wire):
    reader = xbee.FrameReader(escaped)
    frames = reader.feed(wire)
    # Byte-by-byte feeding must give the same frames and counters.
    bytewise = xbee.FrameReader(escaped)
    single = []
    for i in range(len(wire)):
        single += bytewise.feed(wire[i:i + 1])
    counters = [reader.frames, reader.garbage_bytes, reader.bad_checksum, reader.bad_length,
                reader.truncated, reader.pending_bytes()]
    same = single == frames and counters == [
        bytewise.frames, bytewise.garbage_bytes, bytewise.bad_checksum, bytewise.bad_length,
        bytewise.truncated, bytewise.pending_bytes()]
    return {"frames": [hexs(f) for f in frames], "counters": counters, "bytewise_same": same}


def run_xbee_frames(cases):
    results = []
    for case in cases:
        args = [arg(a) for a in case.get("args", [])]
        kwargs = dict((k, arg(v)) for k, v in case.get("kwargs", {}).items())
        data = getattr(xbee, case["builder"])(*args, **kwargs)
        wire1 = xbee.encode(data, False)
        wire2 = xbee.encode(data, True)
        buf = bytearray(len(wire2))
        into_same = (bytes(buf[:xbee.encode_into(buf, data, len(data), True)]) == wire2)
        decoded = xbee.decode(data)
        results.append({
            "frame_data": hexs(data), "wire1": hexs(wire1), "wire2": hexs(wire2),
            "encode_into_same": into_same,
            "decoded": frame_fields(decoded),
            "round_trip": decoded.frame_data() == data,
            "read1": xbee.FrameReader(False).feed(wire1) == [data],
            "read2": xbee.FrameReader(True).feed(wire2) == [data],
        })
    return results


def run_xbee_streams(cases):
    results = []
    for case in cases:
        result = reader_result(case["escaped"], unhex(case["wire"]))
        result["decoded"] = [frame_fields(xbee.decode(unhex(f))) for f in result["frames"]]
        results.append(result)
    return results


def run_xbee_decode_errors(cases):
    return [{"error": error_name(lambda: xbee.decode(unhex(c["frame_data"])))} for c in cases]


def run_vn100_commands(cases):
    results = []
    for case in cases:
        wire = vn100.command(case["body"], case["mode"])
        sentence = vn100.parse(wire)
        results.append({"wire": wire.decode(), "parsed_header": sentence.header,
                         "parsed_mode": sentence.check_mode,
                         "round_trip": (sentence.header + "," + ",".join(sentence.fields)
                                        if sentence.fields else sentence.header)
                         == case["body"]})
    return results


def run_vn100_parse(cases):
    results = []
    for case in cases:
        line = case["line"]
        result = {"error": error_name(lambda: vn100.parse(line))}
        if result["error"] is None:
            sentence = vn100.parse(line)
            result["header"] = sentence.header
            result["fields"] = sentence.fields
            result["mode"] = sentence.check_mode
            if sentence.header == "VNERR":
                result["error_code"] = vn100.error_code(sentence)
        results.append(result)
    return results


def run_ymr_lines(cases):
    results = []
    for case in cases:
        line = bytearray(case["line"].encode())
        out = array("h", [0] * 12)
        ok = vn100.parse_ymr_into(line, len(line), out)
        result = {"ok": ok}
        if ok:
            result["sample"] = list(out)
        results.append(result)
    return results


def run_ymr_format(cases):
    results = []
    for case in cases:
        values = vn100.ymr_register_values(case["ypr"], case["mag"], case["accel"],
                                           case["gyro"])
        sentence = vn100.ymr_sentence(case["ypr"], case["mag"], case["accel"], case["gyro"])
        out = array("h", [0] * 12)
        line = bytearray(sentence)
        results.append({"values": values, "sentence": sentence.decode(),
                        "parsed": vn100.parse_ymr_into(line, len(line), out),
                        "sample": list(out)})
    return results


def run_streams_vn100(cases):
    results = []
    for case in cases:
        reader = vn100.SentenceReader()
        lines = reader.feed(case["text"].encode())
        results.append({"lines": [l.decode() for l in lines], "lines_count": reader.lines,
                        "garbage_bytes": reader.garbage_bytes, "overflow": reader.overflow})
    return results


def _message_fields(message):
    return dict((name, plain(getattr(message, name))) for name in
                (message._FIELDS if hasattr(message, "_FIELDS") else
                 ("node_id", "location", "power_state", "seq", "node_t_ms", "period_ms",
                  "samples")))


def run_motion(cases):
    results = []
    for case in cases:
        builder = case["builder"]
        if builder == "motion":
            a = case["args"]
            samples = array("h", a[6])
            buf = bytearray(motion.MAX_RF_PAYLOAD + 3)
            end = motion.encode_motion_into(buf, 3, a[0], a[1], a[2], a[3], a[4], a[5],
                                            samples, a[7])
            payload = bytes(buf[3:end])
        elif builder == "status":
            status = motion.NodeStatus(**case["kwargs"])
            payload = status.encode()
        else:
            payload = motion.encode_config(motion.NodeConfig(**case["kwargs"]))
        message = motion.decode(payload)
        results.append({"payload": hexs(payload), "kind": message.kind,
                         "fields": _message_fields(message),
                         "round_trip": message.encode() == payload
                         if builder != "config" else motion.encode_config(message) == payload,
                         "fits": len(payload) <= motion.MAX_RF_PAYLOAD})
    return results


def run_motion_errors(cases):
    return [{"error": error_name(lambda: motion.decode(unhex(c["payload"])))} for c in cases]


def run_binary(cases):
    results = []
    for case in cases:
        packet = vn100.encode_binary(case["values"])
        decoded = vn100.decode_binary(packet)
        reader = vn100.BinaryReader()
        found = reader.feed(b"\x00$VN" + packet + b"\xfa" + packet)
        results.append({"packet": hexs(packet), "length": len(packet),
                        "decoded": plain(decoded),
                        "reader": [f == packet for f in found],
                        "reader_counters": [reader.packets, reader.garbage_bytes,
                                            reader.bad_crc, reader.bad_header]})
    return results


def run_binary_errors(cases):
    return [{"error": error_name(lambda: vn100.decode_binary(unhex(c["packet"])))}
            for c in cases]


def run_checksums(cases):
    return [{"crc16": vn100.crc16(unhex(c["data"])), "checksum8": vn100.checksum8(unhex(c["data"]))}
            for c in cases]


RUNNERS = {
    "xbee_frames": run_xbee_frames, "xbee_streams": run_xbee_streams,
    "xbee_decode_errors": run_xbee_decode_errors, "vn100_commands": run_vn100_commands,
    "vn100_parse": run_vn100_parse, "ymr_lines": run_ymr_lines, "ymr_format": run_ymr_format,
    "streams_vn100": run_streams_vn100, "motion": run_motion,
    "motion_errors": run_motion_errors, "binary": run_binary,
    "binary_errors": run_binary_errors, "checksums": run_checksums,
}


def run(vectors):
    results = {}
    for group in RUNNERS:
        results[group] = RUNNERS[group](vectors[group])
    return results


def main(vectors_path):
    with open(vectors_path) as f:
        vectors = json.load(f)
    print(json.dumps(run(vectors)))


if __name__ == "__main__":
    here = sys.argv[0].rsplit("/", 1)[0] if "/" in sys.argv[0] else "."
    if "--write-expected" in sys.argv:
        with open(here + "/vectors.json") as f:
            results = run(json.load(f))
        with open(here + "/expected.json", "w") as f:
            json.dump(results, f, indent=0, sort_keys=True)
            f.write("\n")
    else:
        main(here + "/vectors.json")
