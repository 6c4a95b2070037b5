"""Benchmarks: run planners over cases (runner), tabulate (table) and plot (plot) like the paper."""
