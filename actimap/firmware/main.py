"""Sensor node entry point: runs after boot.py; the firmware lives in lib/ (docs/firmware.md)."""

import node

node.main()
