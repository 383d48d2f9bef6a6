"""The studies floor: statics, linearisation, metrics, validation, sweeps, reports and
the benchmark, each built on the loop.
"""
