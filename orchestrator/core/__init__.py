"""The run core: one closed-loop run from a scenario to its results (docs/orchestrator.md)."""
