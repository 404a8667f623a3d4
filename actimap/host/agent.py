"""The host agent: drivers → bounded inboxes → one pipeline thread → maps on disk.

Threads and why:

- **Driver threads** (XBee coordinator, SCIP, Create, the camera reader) only *post*
  messages into the :class:`Inbox`; posting never blocks.  Each kind of message has its own
  bounded queue and drop rule, so a slow stage costs the newest data of *that* kind and
  never stalls a driver or grows memory: camera frames keep only the latest (a stale frame
  is worthless), scans a few, motion samples and odometry a few seconds' worth.  Drops are
  counted per kind and shown in the status.
- **The pipeline thread** takes messages oldest-first across kinds — except that odometry,
  scans and camera frames, what the robot's pose and the person's position come from, go
  before motion samples, node status and ticks whenever both wait: a pipeline that falls
  behind (a slow machine, a busy moment) then still follows the person, and it is the
  recogniser that lags, by up to its queue's ~30 s, instead of every frame being replaced
  by a newer one before its turn came.  It appends each message to the
  recording (if any) *before* processing it — so ``actimap replay`` feeds a fresh
  :class:`~host.pipeline.Pipeline` exactly what this one saw, in the same order — and after
  each scan asks the follower for a drive command.  Every ``write_period_s`` of wall time
  it takes an :class:`~actimap.host.outputs.OutputSnapshot` (copies, a millisecond or two)
  and hands it over.
- **The writer thread** renders and writes the snapshot's files, each atomically.  Drawing
  and encoding the PNGs takes ~0.1 s; done on the pipeline thread it held up the drive
  commands long enough for the base's 0.5 s watchdog to stop the wheels at 4x.  A snapshot
  not yet written when a newer one comes is replaced.  At shutdown the writer is joined and
  the final outputs are written once more, so the last files are the final state.
  A write that fails (a full disk, an I/O error, a read-only folder) leaves the previous
  files whole, is counted and shown in the progress line and the status, and the run goes
  on; the next write that succeeds replaces them.  A recording that fails stops there
  (readable up to the failure) and the run goes on without it.  If the final outputs or
  the recording could not be written, ``run`` raises that one OutputError at the very end,
  after everything else is done, so the exit status says the files are not the final state.
- **Status** (read-only HTTP, loopback unless told) and the zeroconf advert run in their own
  library threads and read a snapshot under a lock.

``run(until)`` returns when ``until(world_t)`` says so, on :meth:`stop` (Ctrl-C), or when a
fatal error reaches it; the final outputs are written in every case.
"""

from __future__ import annotations

import collections
import threading
from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

from actimap.host.errors import OutputError
from actimap.host.messages import (
    CameraFrame,
    ImuSample,
    InputMessage,
    LaserScan,
    NodeStatus,
    Odometry,
    PersonFix,
    Tick,
)
from actimap.host.outputs import OutputSnapshot
from actimap.host.runtime import WALL, Runtime, Task

if TYPE_CHECKING:  # the agent wires them; it needs their names only to say so
    from actimap.host.control.follower import DriveCommand, Follower
    from actimap.host.pipeline import Pipeline

#: Per message kind: (queue bound, what the bound is for).
INBOX_LIMITS = {
    "imu": 6000,  # ~30 s of three 20 Hz nodes: a hiccup, never a steady backlog
    "status": 200,
    "odometry": 400,  # ~6 s at the Create's 66 Hz stream
    "scan": 4,  # SLAM wants the newest; an old scan only delays it
    "frame": 1,  # tracking wants the newest frame only
    "tick": 8,
}

_KIND = {
    ImuSample: "imu",
    NodeStatus: "status",
    Odometry: "odometry",
    LaserScan: "scan",
    CameraFrame: "frame",
    Tick: "tick",
}

#: Wall (or world) seconds shutdown waits for the output writer to finish a write: drawing
#: and writing take ~0.1 s; one still going after this is stuck on its disk.
WRITER_STOP_S = 30.0

#: Taken before the other kinds when both wait (see the module docstring).
ROBOT_LOOP_KINDS = ("odometry", "scan", "frame")


class Inbox:
    """Bounded per-kind queues; ``post`` drops the oldest of a full kind, never blocks."""

    def __init__(
        self, limits: Mapping[str, int] | None = None, runtime: Runtime | None = None
    ) -> None:
        self.limits = dict(INBOX_LIMITS if limits is None else limits)
        self._queues: dict[str, collections.deque[Any]] = {
            kind: collections.deque() for kind in self.limits
        }
        self._robot_loop = [q for kind, q in self._queues.items() if kind in ROBOT_LOOP_KINDS]
        self._rest = [q for kind, q in self._queues.items() if kind not in ROBOT_LOOP_KINDS]
        self.posted = dict.fromkeys(self.limits, 0)
        self.dropped = dict.fromkeys(self.limits, 0)
        self._ready = (runtime or WALL).condition()

    def post(self, message: InputMessage) -> None:
        kind = _KIND[type(message)]
        with self._ready:
            queue = self._queues[kind]
            if len(queue) >= self.limits[kind]:
                queue.popleft()
                self.dropped[kind] += 1
            queue.append(message)
            self.posted[kind] += 1
            self._ready.notify()

    def take(self, timeout_s: float) -> InputMessage | None:
        """The oldest waiting odometry, scan or frame, else the oldest waiting message of
        any other kind; None after ``timeout_s`` with nothing waiting."""
        with self._ready:
            if not any(self._queues.values()):
                self._ready.wait(timeout_s)
            best = self._oldest(self._robot_loop) or self._oldest(self._rest)
            return best.popleft() if best is not None else None

    def _oldest(self, queues):
        best = None
        for queue in queues:
            if queue and (best is None or queue[0].t < best[0].t):
                best = queue
        return best

    def backlog(self) -> dict[str, int]:
        with self._ready:
            return {kind: len(queue) for kind, queue in self._queues.items()}


class Agent:
    """Wires a :class:`~host.pipeline.Pipeline` to live drivers; see the module docstring.

    ``clock()``: world/host seconds, the time base of every message.  ``drive(v, w)``: the
    base's velocity command (None: no base, nothing is driven).  ``follower``: a
    :class:`~host.control.follower.Follower` or None.  ``recorder``: a
    :class:`~host.recording.Recorder` or None.  ``progress(line)``: where the one-line
    progress report goes every ``progress_period_s`` of wall time (None: nowhere).
    ``extra_status()``: more fields for the status document (driver and link counters).
    ``observers``: objects told what the pipeline did — ``on_record(message, records)``
    after each message (its input and the records it produced), ``on_finish(records)``
    after the final ``pipeline.finish()`` — on the pipeline thread, outside the pipeline's
    lock, so they may read the pipeline and call :meth:`status`; the live view and the
    ROS 2 bag writer are observers, and one must return promptly (it delays the robot).
    """

    def __init__(
        self,
        pipeline: Pipeline,
        out_dir: str,
        clock: Callable[[], float],
        drive: Callable[[float, float], None] | None = None,
        follower: Follower | None = None,
        recorder: Any = None,
        write_period_s: float = 5.0,
        tick_period_s: float = 0.5,
        tick_lag_s: float = 0.5,
        progress: Callable[[str], None] | None = None,
        progress_period_s: float = 1.0,
        extra_status: Callable[[], dict[str, Any]] | None = None,
        agent_id: str = "actimap",
        runtime: Runtime | None = None,
        observers: Sequence[Any] = (),
    ) -> None:
        self.pipeline = pipeline
        self.out_dir = out_dir
        self.clock = clock
        self.drive = drive
        self.follower = follower
        self.recorder = recorder
        self.write_period_s = float(write_period_s)
        self.tick_period_s = float(tick_period_s)
        #: Ticks trail the clock so samples still in a radio batch are not made late.
        self.tick_lag_s = float(tick_lag_s)
        self.progress = progress
        self.progress_period_s = float(progress_period_s)
        self.extra_status = extra_status
        self.observers = list(observers)
        self.agent_id = agent_id
        #: the write and progress periods, the writer thread and the inbox's waits run on
        #: it: the wall clock, or world time on the simulated rig (then a run writes its
        #: outputs at the same world times on any machine)
        self.runtime = runtime or WALL
        self.inbox = Inbox(runtime=self.runtime)
        self.outputs_written = 0
        self.write_errors = 0
        self.last_write_error = None
        self._last_write_reason = None  # its few words, for the progress line
        #: False while the latest write of the outputs failed (the files are older)
        self.outputs_current = True
        #: why the recording stopped, or None while it goes on (or there is none)
        self.recording_error: str | None = None
        self._recording_reason: str | None = None
        self.drive_errors = 0
        self.last_command: DriveCommand | None = None
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._error = None
        self.started_wall = self.runtime.monotonic()
        # the snapshot the writer is to write next (or _STOP_WRITER)
        self._pending: OutputSnapshot | object | None = None
        self._pending_ready = self.runtime.condition()
        self._writer: Task | None = None
        #: snapshots replaced before the writer got to them (it fell behind)
        self.snapshots_skipped = 0
        #: pipeline stalls taken (:meth:`stall`) and the world seconds they lasted
        self.stalls = 0
        self.stalled_s = 0.0
        self._stall_s = 0.0

    # ----------------------------------------------------------------- driver side

    def post(self, message: InputMessage) -> None:
        """Called from driver threads with any input message."""
        self.inbox.post(message)

    def stop(self) -> None:
        self._stop.set()

    def stall(self, seconds: float) -> None:
        """Hold the pipeline for ``seconds`` at its next turn, as a robot computer too busy
        to keep up would: the emulated rig's ``pipeline_stall`` fault, which shows what the
        inbox's drop rules and the base's watchdog do then.  Nothing calls it live."""
        self._stall_s += float(seconds)

    @property
    def stopping(self) -> bool:
        return self._stop.is_set()

    def locked(self, call: Callable[..., Any], *args: Any) -> Any:
        """``call(*args)`` holding the pipeline's lock: how an observer changes the pipeline
        (the fleet link re-scores the map with a new model) without a reader of the status
        or a snapshot seeing it half done."""
        with self._lock:
            return call(*args)

    # ----------------------------------------------------------------- main loop

    def run(self, until: Callable[[float], bool] | None = None) -> Pipeline:
        """Process messages until ``until(t)`` is true or :meth:`stop`; write final outputs."""
        next_write = next_progress = self.runtime.monotonic()
        next_tick = None
        writer = self._writer = self.runtime.spawn(self._write_loop, "output-writer")
        try:
            while not self._stop.is_set():
                now_t = self.clock()
                if until is not None and until(now_t):
                    break
                if self._stall_s:
                    seconds, self._stall_s = self._stall_s, 0.0
                    self.stalls += 1
                    self.stalled_s += seconds
                    self.runtime.sleep(seconds)
                    continue  # the clock has moved on: look again
                if next_tick is None or now_t >= next_tick:
                    self.inbox.post(Tick(t=now_t - self.tick_lag_s))
                    next_tick = now_t + self.tick_period_s
                message = self.inbox.take(0.05)
                if message is not None:
                    self._process(message)
                wall = self.runtime.monotonic()
                if wall >= next_write:
                    self._hand_over(self.snapshot())
                    next_write = wall + self.write_period_s
                if self.progress is not None and wall >= next_progress:
                    self.progress(self.progress_line())
                    next_progress = wall + self.progress_period_s
        finally:
            self._drive(0.0, 0.0)
            self._drain()
            with self._lock:
                records = self.pipeline.finish()
            for observer in self.observers:
                self._observe(observer, observer.on_finish, records)
            self._hand_over(None)  # the writer finishes and stops
            writer.join(timeout=WRITER_STOP_S)
            if writer.is_alive():  # a disk that hangs: do not wait on it
                final = self._failed(
                    OutputError(
                        f"cannot write the outputs to {self.out_dir} (a write there has not "
                        f"finished in {WRITER_STOP_S:g} s); the outputs there are from the last "
                        "write that did",
                        "a write hangs",
                    )
                )
            else:
                final = self._write_counted(self.snapshot())
            if self.recorder is not None:
                self._record(self.recorder.close)
            if self.progress is not None:
                self.progress(self.progress_line())
        if final is not None:
            raise final
        if self.recording_error is not None:
            raise OutputError(self.recording_error, self._recording_reason or "stopped")
        return self.pipeline

    def _drain(self) -> None:
        """Process what is already queued (the last seconds before shutdown)."""
        while True:
            message = self.inbox.take(0.0)
            if message is None:
                return
            self._process(message)

    def _process(self, message) -> None:
        if self.recorder is not None:
            self._record(self.recorder.write, message)
        with self._lock:
            out = self.pipeline.process(message)
        for observer in self.observers:
            self._observe(observer, observer.on_record, message, out)
        if self.follower is None:
            return
        for record in out:
            if isinstance(record, PersonFix):
                self.follower.on_person(record)
        if isinstance(message, LaserScan):
            self.follower.on_pose(*self.pipeline.robot_pose)
            self.follower.on_wearer(self.pipeline.wearer.estimate(message.t))
            self.follower.on_scan(message)
            command = self.follower.command(message.t)
            self.last_command = command
            self._drive(command.v_mps, command.w_rps)

    def _observe(self, observer, call, *args) -> None:
        """``call(*args)``; when ``observer`` is the recorder too (a ROS 2 bag writes its
        derived topics from here), its disk failing stops the recording, not the run."""
        if observer is self.recorder:
            self._record(call, *args)
        else:
            call(*args)

    def _record(self, call, *args) -> None:
        """``call(*args)`` on the recorder; a recording that cannot be written stops there
        (the recorder leaves it readable up to the failure, and counts what it loses) and
        the run goes on.  The first failure is the one kept."""
        try:
            call(*args)
            return
        except OutputError as err:
            failure = err
        except OSError as err:  # a ROS 2 bag's writer says it this way
            reason = err.strerror or str(err)
            failure = OutputError(f"recording stopped ({reason})", reason)
        if self.recording_error is None:
            self.recording_error, self._recording_reason = str(failure), failure.reason

    def _drive(self, v_mps, w_rps) -> None:
        if self.drive is None:
            return
        try:
            self.drive(v_mps, w_rps)
        except Exception:  # a base that is unplugged: its driver reconnects on its own
            self.drive_errors += 1

    # ----------------------------------------------------------------- outputs

    def snapshot(self) -> OutputSnapshot:
        """The outputs as they are now (:class:`OutputSnapshot`), status document included."""
        with self._lock:
            snap = OutputSnapshot.of(self.pipeline)
        snap.status = self.status()
        return snap

    def _write(self, snap) -> None:
        """``map.pgm``, ``map.yaml``, ``map.png``, ``semantic.json``, ``semantic.png`` and
        ``status.json`` (the status document, link and loss counters included) — written
        together and atomically, so a kill or a full disk never leaves a torn file."""
        snap.write(self.out_dir)
        self.outputs_written += 1

    def _write_counted(self, snap):
        """Write ``snap``; a failure (OutputError: the previous files are kept) is counted,
        kept for the status and returned, not raised."""
        try:
            self._write(snap)
        except OutputError as err:
            return self._failed(err)
        self.outputs_current = True
        return None

    def _failed(self, err):
        """Count ``err`` (an OutputError) as a failed write of the outputs; return it."""
        self.write_errors += 1
        self.last_write_error = str(err)
        self._last_write_reason = err.reason
        self.outputs_current = False
        return err

    def _hand_over(self, snap) -> None:
        """Give the writer thread ``snap`` (None: finish and stop), replacing one unwritten."""
        with self._pending_ready:
            if self._pending is not None:
                self.snapshots_skipped += 1
            self._pending = snap if snap is not None else _STOP_WRITER
            self._pending_ready.notify()

    def _write_loop(self) -> None:
        while True:
            with self._pending_ready:
                while self._pending is None:
                    self._pending_ready.wait()
                snap, self._pending = self._pending, None
            if snap is _STOP_WRITER:
                return
            self._write_counted(snap)  # a full disk: in the status; the next one tries again

    def status(self) -> dict[str, Any]:
        """The status document (JSON-able) the HTTP endpoint serves."""
        with self._lock:
            doc = self.pipeline.status()
        doc["agent"] = {
            "id": self.agent_id,
            "uptime_s": round(self.runtime.monotonic() - self.started_wall, 1),
            "outputs_written": self.outputs_written,
            "write_errors": self.write_errors,
            "last_write_error": self.last_write_error,
            "outputs_current": self.outputs_current,
            "recording_error": self.recording_error,
            "snapshots_skipped": self.snapshots_skipped,
            "drive_errors": self.drive_errors,
            "stalls": self.stalls,
            "stalled_s": round(self.stalled_s, 3),
        }
        doc["inbox"] = {
            "posted": dict(self.inbox.posted),
            "dropped": dict(self.inbox.dropped),
            "backlog": self.inbox.backlog(),
        }
        if self.last_command is not None:
            doc["follower"] = {
                "state": self.last_command.state,
                "v_mps": round(self.last_command.v_mps, 3),
                "w_rps": round(self.last_command.w_rps, 3),
            }
        if self.extra_status is not None:
            doc.update(self.extra_status())
        return doc

    def progress_line(self) -> str:
        """The pipeline's line, and what could not be written, while it matters."""
        with self._lock:
            line = self.pipeline.progress_line(
                self.last_command if self.follower is not None else None
            )
        if self.write_errors:
            line += f" | outputs: {self.write_errors} write(s) failed, " + (
                "the latest succeeded"
                if self.outputs_current
                else f"kept from the last good one ({self._last_write_reason})"
            )
        if self.recording_error is not None:
            line += f" | recording stopped ({self._recording_reason})"
        return line


#: What ``_hand_over(None)`` queues: the writer thread's signal to stop.
_STOP_WRITER = object()
