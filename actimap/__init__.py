"""actimap: robot semantic mapping through wearable-sensor human activity recognition.

One import name for the whole distribution, so installing it adds nothing else to
``site-packages``.  The rooms of the design (``../shared/DESIGN.md`` §2) are its
subpackages: ``actimap.protocol`` (wire codecs, MicroPython + CPython),
``actimap.firmware`` (the sensor node's MicroPython source, shipped as data for
``actimap flash``), ``actimap.host`` (the robot computer's agent) and ``actimap.tools``
(emulators, flashing, training, benchmarks).  On the node the codecs are still the
top-level package ``protocol`` (``lib/protocol/*.mpy``): they import each other
relatively, so the same files work under both names.
"""
