"""Project tools: device emulators, flashing, training, paper tables, benchmarks."""
