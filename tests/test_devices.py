"""RobotDevices over the one driver interface, on the simulated rig (no wall clock).

Every driver is opened and started in turn and closed in reverse; a device missing at
start is one DeviceError naming its port, and the drivers already opened are closed again
rather than left reading a half-started robot.
"""

import dataclasses

import pytest

from actimap.host.devices import RobotDevices
from actimap.host.drivers.driver import Driver
from actimap.host.errors import DeviceError
from actimap.tools.simtime.kernel import ORDER
from actimap.tools.simtime.rig import SimulatedRig


def _start(config, until_s):
    """Start RobotDevices for ``config`` on a fresh simulated rig as a kernel process and
    run the kernel to ``until_s``; (devices, the error start raised or None)."""
    rig = SimulatedRig(seed=0).start()
    config = config(rig.config)
    devices = RobotDevices(config, rig.clock, lambda message: None, runtime=rig.runtime)
    raised = []

    def start():
        try:
            devices.start()
        except DeviceError as err:
            raised.append(err)

    rig.kernel.spawn(start, "start-devices", ORDER["agent"])
    try:
        rig.kernel.run(until_s=until_s)
        return devices, (raised[0] if raised else None), rig
    finally:
        rig.stop()


def test_every_driver_is_opened_in_turn_and_reports_under_its_name():
    devices, error, _ = _start(lambda config: config, until_s=3.0)
    assert error is None
    assert [type(d).__name__ for d in devices.drivers] == [
        "XBeeCoordinator", "ScipDriver", "CreateDriver", "CameraCapture"]
    assert all(isinstance(d, Driver) for d in devices.drivers)
    status = devices.status()
    assert list(status) == ["xbee", "hokuyo", "create", "camera"]
    assert status["hokuyo"]["scans"] > 0 and status["create"]["frames"] > 0
    assert status["camera"]["frames"] > 0


def test_a_missing_camera_is_one_error_and_the_opened_drivers_are_closed():
    missing = lambda config: dataclasses.replace(
        config, camera=dataclasses.replace(config.camera, port="sim://no-camera"))
    devices, error, _ = _start(missing, until_s=3.0)
    assert isinstance(error, DeviceError) and "sim://no-camera" in str(error)
    assert len(devices.drivers) == 4           # the camera was tried, and closed with the rest
    assert not devices.xbee.port.connected and not devices.laser.port.connected
    assert not devices.base.port.connected and not devices.camera.connected


def test_a_reader_that_does_not_stop_is_named_and_close_goes_on():
    """close() waits a bounded time for a driver's reader, then names it in one line; a
    reader that ends in time is joined without a word (every driver's close uses this)."""
    import threading

    from actimap.host.drivers.driver import join_reader

    lines = []
    release = threading.Event()
    stuck = threading.Thread(target=release.wait, daemon=True)
    stuck.start()
    assert join_reader(stuck, 0.05, lines.append, "xbee: the reader on /dev/ttyUSB0") is False
    assert lines == ["xbee: the reader on /dev/ttyUSB0 did not stop within 0.05 s; "
                     "closing its port under it"]
    release.set()
    assert join_reader(stuck, 2.0, lines.append, "xbee: the reader on /dev/ttyUSB0") is True
    assert join_reader(None, 2.0, lines.append, "camera") is True
    assert len(lines) == 1
