"""Studies through the FMUs and the master: scenarios, runs, metrics, figures, report, verify, launch,
sweep, bench."""
