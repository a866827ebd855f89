"""Tests of mvsblocks.metrics."""
