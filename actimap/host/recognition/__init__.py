"""Activity recognition (paper §4): body activities, hand gestures, daily activities.

``ActivityRecognizer`` is the online entry point: feed it ``host.messages.ImuSample``
records of the waist, thigh and right-hand nodes and it returns ``BodyActivity``,
``Gesture`` and ``DailyActivity`` records.  Run-time code is numpy only; the models it
loads by default ship in ``host/recognition/models`` and are rebuilt by ``actimap train``.
"""

from actimap.host.recognition.recognizer import ActivityRecognizer, shipped_models

__all__ = ["ActivityRecognizer", "shipped_models"]
