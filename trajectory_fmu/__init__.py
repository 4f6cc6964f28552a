"""The reference generator (Trajectory.fmu): analytic trajectory shapes and their slave."""
