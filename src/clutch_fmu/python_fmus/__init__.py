"""The pythonfmu FMUs: slaves that adapt the plant and the control laws, the status shim, their build."""
