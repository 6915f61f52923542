"""Benchmarks: ``rover_bench <name>`` prints a table and, as its last line, one JSON object."""
