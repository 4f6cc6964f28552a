"""Many runs: controller comparisons and Monte Carlo / grid campaigns on Dask."""
