"""Control: what the robot's wheels should do, as pure state machines over host messages.

``follower`` keeps the tracked person at a set distance ahead (paper §6.1: the human
detector feeds the human follower) and stops for a lost person or an obstacle.
"""
