"""Device drivers: one device each, over a pyserial port opened with ``serial_for_url``.

Drivers convert to SI and REP-103 at their boundary and emit ``host.messages`` records.
"""
