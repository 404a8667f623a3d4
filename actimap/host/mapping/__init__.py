"""The robot's maps: the metric occupancy grid and SLAM, and the semantic layer on top.

``grid``  — :class:`~host.mapping.grid.OccupancyGrid`, log-odds cells, ROS map_server files.
``slam``  — :class:`~host.mapping.slam.Slam`, scan-to-map matching with an odometry prior.
``logs``  — readers and writers of recorded laser + odometry logs (``mines``, ``actimap``).

Everything here is a pure pipeline stage over timestamped ``host.messages`` records: no I/O
except the explicit file readers and writers, so a recorded log replays bit for bit.
"""
