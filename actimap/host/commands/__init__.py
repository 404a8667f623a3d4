"""One module per host-side ``actimap`` verb (see host.cli.COMMANDS)."""
