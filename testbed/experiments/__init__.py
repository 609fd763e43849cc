"""Many episodes: jobs, the worker pool, the results store, comparisons, the reproduction, benchmarks."""
