"""``python -m marlmpc.cli``: the ``marlmpc`` command."""

from marlmpc.cli.app import main

main()
