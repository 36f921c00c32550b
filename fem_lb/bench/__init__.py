"""Benchmark kernels; the scripts under bench/ plot them and write BENCHMARKS.md."""

__all__ = []
