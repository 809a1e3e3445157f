"""clutch-fmu: FMI 2.0 co-simulation FMUs of the electric clutch actuator of Gao et al. (2014).

The plant's physics, numerics and data (`plant`) and the control laws (`control`) are plain Python
with no FMI in them; `python_fmus` adapts them to pythonfmu slaves, `c_fmus` holds the C FMUs,
`fmi_export` what both kinds share, `build` builds them all, and `studies` runs them through the
`cosim` master. All quantities are SI (docs/architecture.md).
"""

__version__ = "0.1.0"
