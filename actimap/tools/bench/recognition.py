"""``actimap bench recognition``: how fast the online recogniser runs on one core.

A synthetic subject's three nodes (waist, thigh, right hand at 20 Hz) are prepared as
``ImuSample`` records first; then the whole stream is pushed sample by sample through
``ActivityRecognizer`` with the shipped models, timing only that.  A window here is one
hop of the recogniser: features of all three sensors, both networks, fusion, one Viterbi
step, the hand's vector quantisation and six HMM forward passes, and the daily filter.
The real-time factor is stream seconds per CPU second (the goal is at least 100).
"""

from actimap.tools.bench import Figure, Stopwatch, rate

HELP = "recognition throughput"


def measure(quick: bool = False) -> list[Figure]:
    from actimap.host.recognition import ActivityRecognizer
    from actimap.tools.recognition_data import record_subject, sample_stream

    rec = record_subject(424242, steps=3 if quick else 12)
    if quick:
        keep = rec.t < 60.0
        rec.t = rec.t[keep]
        for loc in rec.accel:
            rec.accel[loc], rec.gyro[loc] = rec.accel[loc][keep], rec.gyro[loc][keep]
    samples = list(sample_stream(rec))
    recognizer = ActivityRecognizer()
    records = 0
    with Stopwatch() as watch:
        for sample in samples:
            records += len(recognizer.push(sample))
        records += len(recognizer.flush())
    stream_s = float(rec.t[-1] - rec.t[0])
    windows = recognizer.stats["windows"]
    return [
        Figure(
            "windows per second (3 sensors each)",
            rate(windows, watch.cpu),
            "windows/s",
            f"{windows} windows, hop {recognizer.config.hop_s} s",
        ),
        Figure("sensor windows per second", rate(3 * windows, watch.cpu), "windows/s"),
        Figure("samples per second", rate(len(samples), watch.cpu), "samples/s"),
        Figure(
            "real-time factor (one core)",
            stream_s / watch.cpu if watch.cpu > 0 else float("inf"),
            "x",
            f"{stream_s:.0f} s of 3-node data in {watch.cpu:.2f} s CPU, {records} records",
        ),
    ]
