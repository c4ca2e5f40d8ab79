"""Throughput benchmarks of monopick; each script prints JSON lines and a markdown table."""
