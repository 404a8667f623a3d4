"""A small host-side VN-100 driver, for checking a sensor's wiring (``actimap probe vn100``).

On the robot the VN-100 is read by the sensor node's firmware; the host talks to one only
when it is plugged in directly (a USB-serial cable) to see that it answers.  This driver
polls registers over the ASCII protocol (``protocol.vn100``; hardware.md §1): identity
(registers 1–4) and YMR readings (register 27) converted to SI units and REP-103 body axes.

A sensor saved at another baud rate answers nothing at 115200 — a common trap (VectorNav
support: the sensor always boots at its saved baud).  When the first request gets no
answer the driver tries every rate register 5 accepts and says which one worked.
"""

from __future__ import annotations

import math
import time
from array import array
from collections.abc import Sequence
from typing import Any, TextIO

from actimap.host.drivers.port import LINE_LOST, hung_up, open_port
from actimap.host.errors import DeviceError
from actimap.host.messages import Vector3
from actimap.protocol import motion
from actimap.protocol import vn100 as codec

DEFAULT_BAUD = 115200
#: Async headers the sensor may be streaming between replies.
ASYNC_HEADERS = (
    "VNYMR",
    "VNYPR",
    "VNQTN",
    "VNQMR",
    "VNMAG",
    "VNACC",
    "VNGYR",
    "VNMAR",
    "VNYBA",
    "VNYIA",
    "VNIMU",
    "VNDTV",
)


class Vn100:
    """One VN-100 on ``url``; ``open()`` finds its baud rate (trying others if needed)."""

    def __init__(self, url: str, baudrate: int | None = None, reply_timeout_s: float = 0.5) -> None:
        self.url = url
        self.requested_baud = baudrate
        self.baudrate: int | None = None
        self.reply_timeout_s = reply_timeout_s
        self.port: Any = None  # the pyserial port, open between open() and close()
        self.reader = codec.SentenceReader()
        self.skipped_lines = 0

    def open(self) -> Vn100:
        tried = (
            [self.requested_baud]
            if self.requested_baud
            else [DEFAULT_BAUD] + [b for b in codec.BAUD_RATES if b != DEFAULT_BAUD]
        )
        for baud in tried:
            if self.port is None:
                self.port = open_port(self.url, baud, timeout=0.05, device="vn100")
            else:
                self.port.baudrate = baud
            self.port.reset_input_buffer()
            self.reader = codec.SentenceReader()
            try:
                if self.request("VNRRG,01", timeout_s=0.3) is not None:
                    self.baudrate = baud
                    return self
            except codec.Vn100SensorError:
                self.baudrate = baud  # an error reply is still an answer at this rate
                return self
        rates = ", ".join(str(b) for b in tried)
        self.close()
        raise DeviceError(
            f"vn100: no answer on {self.url} at {rates} baud; check the "
            "sensor's power and that TX/RX are not swapped (or pass --baud)"
        )

    def request(self, body: str, timeout_s: float | None = None) -> codec.Sentence | None:
        """Send one command; its reply Sentence, or None on timeout.

        Async output lines in between are skipped; ``$VNERR`` raises ``Vn100SensorError``.
        A line that sends back exactly what was sent is an echo (a loopback, RX tied to TX,
        a terminal echoing), not a sensor: a DeviceError, since a reply to a read always
        carries the register's values after its number.
        """
        sent = codec.command(body)
        self.port.write(sent)
        header = body.split(",")[0]
        deadline = time.monotonic() + (timeout_s or self.reply_timeout_s)
        while time.monotonic() < deadline:
            for line in self.reader.feed(self.port.read(256)):
                if bytes(line).rstrip(b"\r\n") == sent.rstrip(b"\r\n"):
                    raise DeviceError(
                        f"vn100: {self.url} sends back what it is sent (an "
                        "echo, not a sensor); check that TX and RX are not "
                        "tied together"
                    )
                try:
                    sentence = codec.parse(line)
                except codec.Vn100Error:
                    self.skipped_lines += 1
                    continue
                codec.raise_for_error(sentence)
                if sentence.header == header:
                    return sentence
                self.skipped_lines += 1
        return None

    def read_register(self, register: int) -> list[str]:
        """The fields of register ``register`` (without the register number)."""
        reply = self.request("VNRRG,%02d" % register)
        if reply is None:
            raise DeviceError(f"vn100: no reply to reading register {register} on {self.url}")
        return reply.fields[1:]

    def identity(self) -> dict[str, str]:
        return {
            "model": self.read_register(1)[0],
            "hardware_revision": self.read_register(2)[0],
            "serial_number": self.read_register(3)[0],
            "firmware": self.read_register(4)[0],
        }

    def read_ymr(self) -> tuple[Vector3, Vector3, Vector3, Vector3]:
        """One register-27 reading in SI/REP-103: (attitude_rad, accel_mps2, gyro_rps, mag_t).

        Attitude is (roll, pitch, yaw) of the sensor in ENU; vectors are in its FLU body.
        """
        reply = self.request("VNRRG,27")
        if reply is None:
            raise DeviceError(f"vn100: no reply to reading register 27 on {self.url}")
        ypr, mag, accel, gyro = codec.ymr_values(reply)
        return ymr_to_si(ypr, mag, accel, gyro)

    def close(self) -> None:
        if self.port is not None:
            self.port.close()
            self.port = None


def ymr_to_si(
    ypr_deg: Sequence[float],
    mag_gauss: Sequence[float],
    accel_mps2: Sequence[float],
    gyro_rps: Sequence[float],
) -> tuple[Vector3, Vector3, Vector3, Vector3]:
    """VN-100 YMR values (NED body) → (attitude_rad, accel_mps2, gyro_rps, mag_t) REP-103.

    Goes through the motion payload's scaled sample so the project has one NED → FLU/ENU
    conversion (``protocol.motion.motion_to_si``); its resolution (0.01°, 0.005 m/s²,
    0.002 rad/s, 1e-4 gauss) is finer than the sensor's noise.
    """
    values = list(ypr_deg) + list(accel_mps2) + list(gyro_rps) + list(mag_gauss)
    lsb = motion.SAMPLE_LSB_MICRO
    sample = array(
        "h", [max(-32768, min(32767, int(round(v * 1e6 / lsb[i])))) for i, v in enumerate(values)]
    )
    si = motion.motion_to_si(motion.MotionBatch(0, 0, 0, 0, 0, 0, sample))
    return (
        tuple(si.attitude_rad[0].tolist()),
        tuple(si.accel_mps2[0].tolist()),
        tuple(si.gyro_rps[0].tolist()),
        tuple(si.mag_t[0].tolist()),
    )


def probe(port_url: str, out: TextIO, baudrate: int | None = None, readings: int = 3) -> None:
    """``actimap probe vn100 PORT``: identity and a few YMR readings; DeviceError if not."""
    sensor = Vn100(port_url, baudrate)
    try:
        sensor.open()
        ident = sensor.identity()
        note = ""
        if baudrate is None and sensor.baudrate != DEFAULT_BAUD:
            note = f" (not the default {DEFAULT_BAUD}: its saved baud rate)"
        out.write(
            f"vn100 on {port_url} at {sensor.baudrate} baud{note}: {ident['model']} "
            f"hardware {ident['hardware_revision']}, firmware {ident['firmware']}, "
            f"serial {ident['serial_number']}\n"
        )
        for _ in range(readings):
            attitude, accel, gyro, _mag = sensor.read_ymr()
            roll, pitch, yaw = (math.degrees(a) for a in attitude)
            out.write(
                f"  roll {roll:+7.2f}° pitch {pitch:+7.2f}° yaw {yaw:+7.2f}°  accel "
                f"({accel[0]:+.2f}, {accel[1]:+.2f}, {accel[2]:+.2f}) m/s²  gyro "
                f"({gyro[0]:+.3f}, {gyro[1]:+.3f}, {gyro[2]:+.3f}) rad/s\n"
            )
    except codec.Vn100Error as err:  # an error reply, or a reading no VN-100 gives
        raise DeviceError(f"vn100 on {port_url}: {err}") from err
    except LINE_LOST as err:
        raise hung_up("vn100", port_url, err) from err
    finally:
        sensor.close()
