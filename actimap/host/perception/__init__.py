"""Perception: where the person is, from the robot's camera (paper §3.3, §6.1).

``camera`` holds the camera model (pinhole intrinsics and the mount's height and pitch) and
the OpenCV capture that reads a device index, a video file or an IP camera's URL;
``colour_tracker`` finds the person's coloured shirt in a frame and turns it into a
:class:`host.messages.PersonFix` (bearing, range, confidence, and the map position when
the robot's pose is known).  The tracker is a pure function of a frame and a pose, so a
recorded session replays exactly.
"""
