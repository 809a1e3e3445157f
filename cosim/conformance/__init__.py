"""The FMI 2.0 conformance checker: static and dynamic rules, waivers, cross-check, third-party hosts."""
