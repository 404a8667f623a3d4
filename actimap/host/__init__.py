"""actimap host: the agent that runs on the robot computer.

Layers (imports point down only): ``drivers`` (one device each, over pyserial) →
``recognition``/``perception``/``mapping``/``control`` (pure pipelines over timestamped
messages) → ``agent``/``cli`` (wiring). See docs/architecture.md.
"""

__version__ = "0.1.0"
