"""Board HAL for a Raspberry Pi Pico (RP2040) sensor node.

Pin table (docs/firmware.md has the wiring diagram and the parts):

=========================  =======  ==========================================================
signal                     GPIO     notes
=========================  =======  ==========================================================
VN-100 UART RX / TX        GP1/GP0  UART0, 115200 8N1 (the VN-100's factory baud)
XBee DOUT / DIN            GP5/GP4  UART1, 9600 at first (factory BD=3), 115200 after ATBD7
ADXL362 SCK / MOSI / MISO  GP18/19/16  SPI0, mode 0, 5 MHz (the part allows 1-8 MHz)
ADXL362 CS                 GP17     active low
ADXL362 INT1               GP20     input; AWAKE mapped on it (high = moving)
VN-100 power gate          GP21     high = supply on (P-MOSFET high-side switch driver)
XBee SLEEP_RQ (pin 9)      GP22     high = pin doze (SM=2)
Battery sense              GP26     ADC0, 1:2 divider from the LiPo
=========================  =======  ==========================================================

Same interface as ``board_unix``; the clock is the MCU's own ``ticks_ms`` (world time is
real time on a body).  Not run in this repository's tests (no board attached); the unix HAL
is, against the emulators.
"""

import time

import machine

READY_VN100 = 1
READY_XBEE = 2
READY_INT1 = 4

_CLOCK_MASK = 0x3FFFFFFF

PIN_VN_TX, PIN_VN_RX = 0, 1
PIN_XB_TX, PIN_XB_RX = 4, 5
PIN_SCK, PIN_MOSI, PIN_MISO, PIN_CS = 18, 19, 16, 17
PIN_INT1 = 20
PIN_VN_POWER = 21
PIN_XB_SLEEP = 22
PIN_BATTERY_ADC = 26


class Board:
    name = "rp2"

    def __init__(self, wiring_path=None):
        self._vn = machine.UART(0, baudrate=115200, tx=machine.Pin(PIN_VN_TX),
                                rx=machine.Pin(PIN_VN_RX), timeout=0, rxbuf=1024)
        self._xb = machine.UART(1, baudrate=9600, tx=machine.Pin(PIN_XB_TX),
                                rx=machine.Pin(PIN_XB_RX), timeout=0, rxbuf=512)
        self._spi = machine.SPI(0, baudrate=5000000, polarity=0, phase=0,
                                sck=machine.Pin(PIN_SCK), mosi=machine.Pin(PIN_MOSI),
                                miso=machine.Pin(PIN_MISO))
        self._cs = machine.Pin(PIN_CS, machine.Pin.OUT, value=1)
        self._int1_pin = machine.Pin(PIN_INT1, machine.Pin.IN)
        self._power = machine.Pin(PIN_VN_POWER, machine.Pin.OUT, value=0)
        self._sleep_rq = machine.Pin(PIN_XB_SLEEP, machine.Pin.OUT, value=0)
        self._adc = machine.ADC(PIN_BATTERY_ADC)
        self._edge = 0
        self._int1_pin.irq(self._on_int1, machine.Pin.IRQ_RISING | machine.Pin.IRQ_FALLING)
        self.int1 = self._int1_pin.value()

    def _on_int1(self, pin):
        self._edge = 1

    def ticks_ms(self):
        return time.ticks_ms() & _CLOCK_MASK

    def sleep_ms(self, ms):
        if ms > 0:
            time.sleep_ms(ms)

    def ticks_add(self, ticks, ms):
        return time.ticks_add(ticks, ms)

    def ticks_diff(self, a, b):
        return time.ticks_diff(a, b)

    def nap(self, ms):
        """Light sleep between samples (clocks stopped: the UARTs receive nothing)."""
        if ms > 0:
            machine.lightsleep(ms)

    def wait(self, ms):
        deadline = time.ticks_add(time.ticks_ms(), ms)
        while True:
            mask = 0
            if self._vn.any():
                mask |= READY_VN100
            if self._xb.any():
                mask |= READY_XBEE
            if self._edge:
                mask |= READY_INT1
            if mask or time.ticks_diff(deadline, time.ticks_ms()) <= 0:
                return mask
            machine.idle()

    def lightsleep(self, ms):
        self.service_int1()
        if not self.int1:
            machine.lightsleep(ms)   # a GPIO edge (INT1) ends it early on the RP2040
        return self.service_int1()

    def vn_read(self, buf, n):
        got = self._vn.readinto(buf, n)
        return got if got else 0

    def vn_write(self, buf, n):
        return self._vn.write(buf, n)       # a stream's write(buf, max_len): no slice made

    def xb_read(self, buf, n):
        got = self._xb.readinto(buf, n)
        return got if got else 0

    def xb_write(self, buf, n):
        return self._xb.write(buf, n)

    def xb_baud(self, baud):
        self._xb.init(baudrate=baud)

    def vn_power(self, on):
        self._power.value(1 if on else 0)

    def xbee_sleep_rq(self, asserted):
        """SLEEP_RQ high only once the UART has shifted out the last frame written: the
        radio finishes what it has received before it sleeps but ignores serial input
        once asleep (802.15.4 manual 90000982, "Sleep Mode"), and ``write`` returns while
        the bytes are still in the UART's buffers (a 30-byte frame is 2.6 ms at 115200).
        ``UART.flush`` waits for them; micropython/micropython#13377 times it on the
        RP2040 (11 ms for 11 bytes at 9600 on 1.21; 785 ms on 1.22.0-1.22.1, a bug)."""
        if asserted:
            self._xb.flush()
        self._sleep_rq.value(1 if asserted else 0)

    def battery_mv(self):
        return self._adc.read_u16() * 6600 // 65535

    def service_int1(self):
        self._edge = 0
        self.int1 = self._int1_pin.value()
        return self.int1

    def refresh_int1(self):
        return self.service_int1()

    def spi_transfer(self, mosi, miso, n):
        self._cs.value(0)
        self._spi.write_readinto(memoryview(mosi)[:n], memoryview(miso)[:n])
        self._cs.value(1)
