"""What every FMI 2.0 host here shares (the master, the conformance checker, the host comparison): the
status names, the model description read safely, one instance on fmpy's FMU2Slave with its log."""
