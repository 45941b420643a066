"""``make bench``: benchmarks that print medians and ratios (never timed tests)."""
