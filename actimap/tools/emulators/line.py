"""A digital input line of an emulated device, driven over a unix socket.

Some device pins are driven by the sensor node's MCU: the VN-100's supply (through a
power-gate pin) and the XBee's SLEEP_RQ.  In Python an emulator exposes them as methods
(``Vn100Emulator.power(on)``, ``XBeeNetworkEmulator.set_sleep_rq(node, asserted)``); the
firmware running on the real ``micropython`` binary reaches the same pin through this
socket, as its unix HAL's ``Pin.value(v)``.

Framing: every byte the client sends is one level, ``b"1"`` (high) or ``b"0"`` (low);
any other byte is skipped and counted in ``framing_errors``.  Each level is answered
with the same byte once ``on_level`` has returned, i.e. once the device has seen it: a
pin's level reaches the part the moment the MCU writes it, but a socket is another
channel than the device's UART pty, so a client that waits for the answer before its
next UART write keeps the level between the bytes written before and after it (the
XBee emulator takes the UART bytes already written before it applies SLEEP_RQ).
MicroPython connects with ``s.connect(struct.pack('H', socket.AF_UNIX) + path + b'\\0')``.
"""

import os
import select
import socket
import threading
from typing import Callable


class LineSocket:
    """Calls ``on_level(high: bool)`` for each level a client writes to ``path``."""

    def __init__(self, path: str, on_level: Callable[[bool], None], name: str = "line") -> None:
        self.path = path
        self.on_level = on_level
        self.name = name
        self.framing_errors = 0
        self._listener: socket.socket | None = None
        self._thread: threading.Thread | None = None
        self._running = False

    def start(self) -> "LineSocket":
        if os.path.exists(self.path):
            os.unlink(self.path)
        self._listener = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        self._listener.bind(self.path)
        self._listener.listen(2)
        self._running = True
        self._thread = threading.Thread(target=self._serve, name=self.name, daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._running = False
        if self._thread:
            self._thread.join(timeout=2)
        if self._listener:
            self._listener.close()
        if os.path.exists(self.path):
            os.unlink(self.path)

    def _serve(self):
        clients = []
        while self._running:
            try:
                ready, _, _ = select.select([self._listener] + clients, [], [], 0.05)
            except (OSError, ValueError):
                break
            for sock in ready:
                if sock is self._listener:
                    clients.append(self._listener.accept()[0])
                    continue
                try:
                    data = sock.recv(256)
                except OSError:
                    data = b""
                if not data:
                    clients.remove(sock)
                    sock.close()
                    continue
                for byte in data:
                    if byte in (0x30, 0x31):
                        self.on_level(byte == 0x31)
                        self._answer(sock, byte)
                    else:
                        self.framing_errors += 1
        for sock in clients:
            sock.close()

    @staticmethod
    def _answer(sock, level):
        """The level back to the client (a client that has gone is dropped at its next read)."""
        try:
            sock.sendall(bytes((level,)))
        except OSError:
            pass
