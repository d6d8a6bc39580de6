"""Benchmarks that print JSON: ``python -m agile_rl.bench env``."""
