"""cosim: a generic FMI 2.0 co-simulation master and conformance checker. Knows nothing of clutches.

- `cosim.ssp`: reading system files (SSD, SSP archives, SSV parameter sets), safe XML, units;
- `cosim.master`: the master: `System.load(path).run(...)` (master/system.py) flattens a system into a
  plan, steps its FMUs on an integer nanosecond time base (Gauss-Seidel or Jacobi, multi-rate) and
  records the results; `python -m cosim run SYSTEM ...` from the command line (cli.py);
- `cosim.conformance`: FMI 2.0 conformance of any co-simulation FMU, static and dynamic rules, waivers,
  cross-check files and third-party hosts (`clutch-fmu check`).
"""
