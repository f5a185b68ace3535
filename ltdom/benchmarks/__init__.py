"""Benchmarks behind `ltdom bench`; their JSON output lives in bench/."""
