"""Device emulators and the simulated world they sense (docs/architecture.md)."""
