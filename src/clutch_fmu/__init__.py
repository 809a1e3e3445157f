"""clutch-fmu: FMI 2.0 co-simulation FMUs of the electric clutch actuator of Gao et al. (2014).

The physics (`plant`, `spring`, `friction`, `voltage_map`), the numerics (`rodas`, `stickslip`) and
the parameter data (`parameters`) are plain Python with no FMI in them; `clutch_fmu.fmu` adapts them
to pythonfmu slaves and builds the FMUs. All quantities are SI.
"""

__version__ = "0.1.0"
