"""The ``uamkit`` command line: a thin shell over library functions."""
