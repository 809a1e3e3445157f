"""FMI adapters: pythonfmu slave classes over the FMI-free domain code, and what describes them."""
