"""Benchmarks shipped with uamkit (``uamkit bench ...``): speed targets are checked here, never
by timed unit tests."""
