"""Helpers of :mod:`mvsblocks.train`: options, data, checkpoints, distributed set-up, validation.

Use :mod:`mvsblocks.train` (the entry module); these modules are its implementation.
"""
