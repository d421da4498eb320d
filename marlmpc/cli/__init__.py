"""The ``marlmpc`` command line (the console script runs ``marlmpc.cli.main``).

Modules: ``app`` (entry point, help, global set-up), ``commands`` (one typed function per
subcommand), ``tasks`` (what the evaluation, figure and report commands do), ``training``
(what ``train`` and ``quickstart`` do, and the training console).
"""

from marlmpc.cli.app import main

__all__ = ["main"]
