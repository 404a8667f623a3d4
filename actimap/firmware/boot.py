"""Runs first at power-up, before main.py: nothing to set up beyond the defaults.

The node keeps the REPL on USB (for ``mpremote``) and takes its settings from
``node_config.json``, written by ``actimap flash``.
"""
