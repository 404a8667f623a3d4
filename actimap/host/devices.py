"""Open every device a :class:`~host.config.RobotConfig` names and feed their messages on.

One place that knows which driver serves which device: the XBee coordinator (motion
samples and node status), the URG-04LX (scans), the Create (odometry, and the ``drive``
the follower commands), and the camera (frames).  Every driver has the one interface of
:class:`~actimap.host.drivers.driver.Driver`, so they are opened and started in turn,
their counters gathered and they are closed in reverse, in loops.  Each driver posts into
``post(message)`` from its own thread; the agent's inbox takes it from there.  A device
that is missing at start is a :class:`~host.errors.DeviceError` naming its port; one that
drops out later is reconnected by its driver with backoff while the rest keep running.
"""

import math
from collections.abc import Callable
from typing import Any

from actimap.host.config import RobotConfig
from actimap.host.drivers.camera import CameraCapture
from actimap.host.drivers.create import CreateDriver
from actimap.host.drivers.driver import Driver
from actimap.host.drivers.scip import ScipDriver
from actimap.host.drivers.xbee import XBeeCoordinator
from actimap.host.messages import InputMessage
from actimap.host.perception.camera import CameraModel
from actimap.host.runtime import WALL, Runtime


class RobotDevices:
    """The live drivers of one robot; ``start()`` opens them, ``stop()`` closes them."""

    def __init__(
        self,
        config: RobotConfig,
        clock: Callable[[], float],
        post: Callable[[InputMessage], None],
        log: Callable[[str], None] | None = None,
        runtime: Runtime | None = None,
    ) -> None:
        self.config = config
        self.clock = clock
        #: every driver's deadlines, pauses and reader threads (see actimap.host.runtime)
        self.runtime = runtime or WALL
        self.post = post
        self._log = log or (lambda line: None)
        self.xbee: XBeeCoordinator | None = None
        self.laser: ScipDriver | None = None
        self.base: CreateDriver | None = None
        self.camera: CameraCapture | None = None
        #: the drivers opened so far, in the order they were opened
        self.drivers: list[Driver] = []

    @property
    def camera_model(self) -> CameraModel:
        cam = self.config.camera
        return CameraModel(cam.width, cam.height, math.radians(cam.hfov_deg))

    def start(self) -> "RobotDevices":
        cfg = self.config
        common: dict[str, Any] = dict(clock=self.clock, log=self._log, runtime=self.runtime)
        nodes = {n.node_id: n.location for n in cfg.nodes}
        self.xbee = XBeeCoordinator(
            cfg.xbee.port,
            baudrate=cfg.xbee.baud or 115200,
            nodes=nodes,
            on_message=self.post,
            **common,
        )
        self.laser = ScipDriver(
            cfg.hokuyo.port, baudrate=cfg.hokuyo.baud or 115200, on_scan=self.post, **common
        )
        self.base = CreateDriver(
            cfg.create.port,
            model=cfg.create.model,
            baudrate=cfg.create.baud,
            on_odometry=self.post,
            **common,
        )
        self.camera = CameraCapture(cfg.camera.port, on_frame=self.post, **common)
        try:
            # the radio first, the camera last; each reads before the next opens
            for driver in (self.xbee, self.laser, self.base, self.camera):
                self.drivers.append(driver)
                driver.open()
                driver.start()
        except BaseException:
            self.stop()
            raise
        return self

    def drive(self, v_mps: float, w_rps: float) -> None:
        if self.base is not None and self.base in self.drivers:
            self.base.drive(v_mps, w_rps)

    def stop(self) -> None:
        # The wheels stop first: closing the other drivers waits on their readers.
        if self.base is not None and self.base in self.drivers:
            try:
                self.base.stop()
            except Exception:  # the base may already be gone; closing goes on
                pass
        for driver in reversed(self.drivers):
            try:
                driver.close()
            except Exception:
                pass

    def status(self) -> dict[str, Any]:
        """Driver counters for the status document (loss statistics per node included)."""
        return {driver.name: driver.stats() for driver in self.drivers}
