"""A whole sensor node in simulated time: the firmware's source on the simulation board.

The simulated-time counterpart of ``tools.emulators.node.FirmwareNode``: the same node
— its VN-100 emulator (off until the firmware powers it, seeded by the node id), its
ADXL362 (the emulator's register core, same seed) and its radio in an
``XBeeNetworkEmulator`` — with the unchanged firmware (``Node(board, config).start();
.run()``, a private copy per node from :mod:`.firmware_loader`) running as a kernel
process on a :class:`~.board.SimBoard` instead of the ``micropython`` binary on ptys.
The firmware configures its factory radio itself, as on the live rig.

The node config is what ``FirmwareNode`` gives its node: the firmware's own ``DEFAULTS``
(what ``node.load_config`` falls back to) with ``node_id`` and ``location``, updated with
``config``.
"""

from __future__ import annotations

import functools
from typing import TYPE_CHECKING, Any

from actimap.tools.emulators.adxl362 import worn_by
from actimap.tools.emulators.vn100 import Vn100Emulator
from actimap.tools.simtime import board as board_hal
from actimap.tools.simtime.board import PowerOff, SimBoard
from actimap.tools.simtime.firmware_loader import load_firmware
from actimap.tools.simtime.kernel import ORDER, SimProcess
from actimap.tools.simtime.line import DeviceEnd

if TYPE_CHECKING:  # the rig builds the network and the simulation; a node only names them
    from actimap.tools.emulators.sim import Simulation
    from actimap.tools.emulators.xbee import XBeeNetworkEmulator


class SimNode:
    """One body-worn node on a simulated rig: ``SimNode(sim, network, node_id, location,
    config=None)``; ``start()``, ``stop()``, ``counters()``.

    ``sim`` is a ``Simulation`` built with a kernel and ``network`` an
    ``XBeeNetworkEmulator`` on it whose nodes include ``node_id``.  ``.vn100``, ``.adxl362``,
    ``.board``, ``.firmware`` (the node's module copies) and ``.node`` (the firmware's
    ``Node``) are there to inspect.
    """

    #: What runs the firmware (the rig's start-up line and endpoints say it, as the live
    #: rig's FirmwareNode does).
    interpreter_name = "cpython (simulation board)"

    def __init__(
        self,
        sim: Simulation,
        network: XBeeNetworkEmulator,
        node_id: int,
        location: str,
        config: dict[str, Any] | None = None,
        *,
        vn100_options: dict[str, Any] | None = None,
        battery_mv: int = 3900,
    ) -> None:
        if sim.kernel is None:
            raise ValueError("SimNode needs a Simulation in simulated time (kernel=...)")
        if node_id not in network.radios:
            raise ValueError("node %r has no radio in the XBee network" % (node_id,))
        self.sim = sim
        self.kernel = sim.kernel  # not None: checked above
        self.network = network
        self.node_id = int(node_id)
        self.location = location
        # the board sets the VN-100 UART's speed (as board_rp2 does), so the emulator can
        # check it, unlike on the live rig's ptys
        options: dict[str, Any] = dict(powered=False, node_seed=self.node_id, check_baud=True)
        options.update(vn100_options or {})
        self.vn100 = Vn100Emulator(sim, location, **options)
        self.adxl362 = worn_by(sim.person, location, seed=self.node_id)
        self._config = config
        self._battery_mv = battery_mv
        self.process: SimProcess | None = None
        self._boot()

    def _boot(self) -> None:
        """A fresh MCU: its own copy of the firmware, the board and ``Node``; the UARTs'
        receive buffers empty."""
        self.firmware = load_firmware(board_hal)
        self.config = dict(
            self.firmware.node.DEFAULTS, node_id=self.node_id, location=self.location
        )
        self.config.update(self._config or {})
        vn_link = self.vn100.link
        assert isinstance(vn_link, DeviceEnd), "a node in simulated time has simulated lines"
        vn_line = vn_link.line
        xb_line = self.network.radios[self.node_id].link.line
        for line in (vn_line, xb_line):
            line.host.rx.clear()
        self.board = SimBoard(
            self.kernel,
            vn_line,
            xb_line,
            self.adxl362,
            vn_power=self.vn100.power,
            xbee_sleep_rq=functools.partial(self.network.set_sleep_rq, self.node_id),
            battery_mv=self._battery_mv,
        )
        self.node = self.firmware.node.Node(self.board, self.config)

    def start(self) -> "SimNode":
        """Start the VN-100 emulator and the firmware (from the current world time).
        After :meth:`stop` this is a power-on reset: the firmware starts from scratch
        (module state and counters too), as a node does after a reboot."""
        if self.process is None:
            self.vn100.start()
        else:
            self._boot()
        self.process = self.kernel.spawn(
            self._run, "node %d firmware" % self.node_id, ORDER["firmware"]
        )
        return self

    def _run(self) -> None:
        try:
            self.node.start()
            self.node.run()
        except PowerOff:
            pass

    def stop(self) -> None:
        """Cut the node's supply: the firmware ends at its next blocking call (once the
        kernel runs on) and the VN-100 goes dark.  Its emulator stays, unpowered, for a
        later :meth:`start` (stopping it here could leave two serving the line: its loop
        notices a stop only when it next wakes); ``Kernel.close`` ends it with the run."""
        self.board.power_off()
        self.vn100.power(False)

    def __enter__(self) -> "SimNode":
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    @property
    def alive(self) -> bool:
        return self.process is not None and self.process.is_alive()

    def counters(self) -> dict[str, int]:
        """The firmware's own counters (samples, batches, power states, radio, drivers)
        and the board's UART overruns and bytes lost to a nap."""
        node, radio, vn, adxl = self.node, self.node.radio, self.node.vn, self.node.adxl
        return {
            "samples": node.samples,
            "batches": node.batches,
            "accel_samples": node.accel_samples,
            "accel_batches": node.accel_batches,
            "sleeps": node.sleeps,
            "wakes": node.wakes,
            "vn_failures": node.vn_failures,
            "tx_frames": radio.tx_frames,
            "tx_ok": radio.tx_ok,
            "tx_failures": radio.tx_failures,
            "tx_retries": radio.tx_retries,
            "tx_dropped": radio.tx_dropped,
            "wake_failures": radio.wake_failures,
            "vn100_bad": vn.bad,
            "vn100_errors": vn.errors,
            "vn100_no_answer": vn.no_answer,
            "vn100_garbage": vn.reader.garbage_bytes,
            "fifo_lost": adxl.fifo_lost,
            "vn100_overruns": self.board.overruns["vn100"],
            "xbee_overruns": self.board.overruns["xbee"],
            "vn100_napped": self.board.napped_bytes["vn100"],
            "xbee_napped": self.board.napped_bytes["xbee"],
            "radio_wakes": radio.wakes,
        }
