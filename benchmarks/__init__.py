"""Performance benchmarks of quadsafe_ros (not part of the test run).

Each ``benchmarks/bench_<topic>.py`` is runnable as ``python -m benchmarks.bench_<topic>``
and prints its figures; ``python -m benchmarks`` runs them all in turn. See README.md.
"""
