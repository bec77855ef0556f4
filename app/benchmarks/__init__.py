"""Benchmarks of the running service (`balance bench api`, `balance bench subject-region`)."""
