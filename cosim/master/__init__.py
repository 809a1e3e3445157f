"""The co-simulation master: the plan, the algorithm (its loop calling observers and manipulators at
fixed points), the system, signals, the recording observer and recorder, FMU loading, fast calls."""
