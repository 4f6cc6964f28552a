"""Exchange with other engines: SSP packages, the single-FMU container, FMU validation."""
