"""Wire codecs shared by the sensor-node firmware (MicroPython) and the host (CPython).

``xbee``   XBee API frames (API mode 1 and 2), stream reader, encoding into caller buffers.
``vn100``  VectorNav VN-100 ASCII sentences and binary output packets.
``motion`` the node <-> host application payload carried inside XBee frames.

Byte tables: ``docs/protocol.md``.  No I/O and no clocks live here, and the sample path
allocates nothing, so the same files run on the node under ``micropython.heap_lock()``.
"""
