"""The clutch actuator plant: its physics, its data and their solvers (FMI-free, SI)."""
