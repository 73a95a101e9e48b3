"""Benchmarks of fusionnav against named peers (``make bench``); figures, not tests."""
