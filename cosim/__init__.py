"""cosim: a generic FMI 2.0 co-simulation master (SSP systems, multi-rate stepping). Knows nothing
of clutches. Not yet implemented: see issue 4."""
