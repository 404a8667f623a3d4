"""Open every device a :class:`~host.config.RobotConfig` names and feed their messages on.

One place that knows which driver serves which device: the XBee coordinator (motion
samples and node status), the URG-04LX (scans), the Create (odometry, and the ``drive``
the follower commands), and the camera (frames, read on a thread of its own because
OpenCV's capture blocks).  Each driver posts into ``post(message)`` from its own thread;
the agent's inbox takes it from there.  A device that is missing at start is a
:class:`~host.errors.DeviceError` naming its port; one that drops out later is reconnected
by its driver with backoff while the rest keep running.
"""

import math
import threading

from actimap.host.drivers.create import CreateDriver
from actimap.host.drivers.scip import ScipDriver
from actimap.host.drivers.xbee import XBeeCoordinator
from actimap.host.messages import CameraFrame
from actimap.host.perception.camera import CameraCapture, CameraModel
from actimap.host.runtime import WALL


class RobotDevices:
    """The live drivers of one robot; ``start()`` opens them, ``stop()`` closes them."""

    def __init__(self, config, clock, post, log=None, runtime=None):
        self.config = config
        self.clock = clock
        #: every driver's deadlines, pauses and reader threads (see actimap.host.runtime)
        self.runtime = runtime or WALL
        self.post = post
        self._log = log or (lambda line: None)
        self.xbee = self.laser = self.base = self.camera = None
        self._camera_thread = None
        self._stopping = threading.Event()

    @property
    def camera_model(self):
        cam = self.config.camera
        return CameraModel(cam.width, cam.height, math.radians(cam.hfov_deg))

    def start(self):
        cfg = self.config
        try:
            nodes = {n.node_id: n.location for n in cfg.nodes}
            self.xbee = XBeeCoordinator(cfg.xbee.port, baudrate=cfg.xbee.baud or 115200,
                                        nodes=nodes, clock=self.clock, on_message=self.post,
                                        log=self._log, runtime=self.runtime)
            self.xbee.open()
            self.xbee.start()
            self.laser = ScipDriver(cfg.hokuyo.port, baudrate=cfg.hokuyo.baud or 115200,
                                    clock=self.clock, on_scan=self.post, log=self._log,
                                    runtime=self.runtime)
            self.laser.connect()
            self.laser.start()
            self.base = CreateDriver(cfg.create.port, model=cfg.create.model,
                                     baudrate=cfg.create.baud, clock=self.clock,
                                     on_odometry=self.post, log=self._log,
                                     runtime=self.runtime)
            self.base.connect()
            self.camera = CameraCapture(cfg.camera.port, clock=self.clock, log=self._log,
                                        runtime=self.runtime).open()
            self._camera_thread = self.runtime.spawn(self._read_camera, "camera")
        except BaseException:
            self.stop()
            raise
        return self

    def drive(self, v_mps, w_rps):
        if self.base is not None:
            self.base.drive(v_mps, w_rps)

    def _read_camera(self):
        while not self._stopping.is_set():
            got = self.camera.read()
            if got is None:
                if self.camera.ended:
                    return
                continue
            t, frame = got
            self.post(CameraFrame(t=t, image=frame))

    def stop(self):
        self._stopping.set()
        if self.base is not None:
            try:
                self.base.stop()
            except Exception:   # the base may already be gone; closing goes on
                pass
        for driver in (self.base, self.laser, self.xbee):
            if driver is not None:
                try:
                    driver.close()
                except Exception:
                    pass
        if self._camera_thread is not None:
            self._camera_thread.join(timeout=5.0)
        if self.camera is not None:
            self.camera.close()

    def status(self):
        """Driver counters for the status document (loss statistics per node included)."""
        doc = {}
        if self.xbee is not None:
            doc["xbee"] = self.xbee.stats()
        if self.laser is not None:
            doc["hokuyo"] = {"scans": self.laser.scans, "garbage_bytes": self.laser.garbage_bytes,
                             "bad_blocks": self.laser.bad_blocks, "restarts": self.laser.restarts,
                             "disconnects": self.laser.port.disconnects,
                             "reconnects": self.laser.port.reconnects}
        if self.base is not None:
            doc["create"] = {"frames": getattr(self.base, "frames", 0),
                             "watchdog_stops": getattr(self.base, "watchdog_stops", 0),
                             "safety_stops": getattr(self.base, "safety_stops", 0),
                             "disconnects": self.base.port.disconnects,
                             "reconnects": self.base.port.reconnects}
        if self.camera is not None:
            doc["camera"] = {"frames": self.camera.frames,
                             "disconnects": self.camera.disconnects,
                             "reconnects": self.camera.reconnects}
        return doc
