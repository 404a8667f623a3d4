"""Picks the board HAL: the RP2040 on a Pico, the unix HAL (emulators) anywhere else."""

import sys

if sys.platform == "rp2":
    from board_rp2 import Board, READY_VN100, READY_XBEE, READY_INT1  # noqa: F401
else:
    from board_unix import Board, READY_VN100, READY_XBEE, READY_INT1  # noqa: F401
