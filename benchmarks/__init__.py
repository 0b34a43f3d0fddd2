"""crustflow benchmarks: ``make bench`` (``python -m benchmarks``). Never run by ``make test``."""
