"""The co-simulation master: the plan, the algorithm, the system, signals, recorder, FMU loading."""
