"""What a recording's header says it is, and the largest frame it may hold: the same for
JSON Lines and ROS 2 bags.

Both formats (``host.recording``, ``host.rosbag``) write and check this header, and
``host.recording.open_recording`` opens either; the pair lives here so the bag module
need not import the JSON Lines one back.
"""

FORMAT = "actimap-recording"
VERSION = 1
#: The largest camera frame a recording of either format may hold (docs/limits.md).
MAX_IMAGE_PIXELS = 4096 * 4096
