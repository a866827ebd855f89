"""The ``mvsblocks`` command: its entry point (:func:`main`), options builder and error reporting.

- :mod:`~mvsblocks.apps.cli.main`: the subcommands and :func:`main`.
- :mod:`~mvsblocks.apps.cli.options`: flags derived from the settings dataclasses, and back.
- :mod:`~mvsblocks.apps.cli.errors`: the one-line reports of the errors a user can fix.
"""

from mvsblocks.apps.cli.main import main

__all__ = ["main"]
