"""The ``marlmpc`` command line: one tyro subcommand per task.

Every subcommand is a small typed function here whose body imports the heavy modules it
needs, so ``marlmpc --help`` and ``marlmpc --version`` stay fast. A subcommand is added to
``_commands()`` only once it works end to end.
"""

from __future__ import annotations

import sys
from collections.abc import Callable

from marlmpc import __version__

_DESCRIPTION = (
    "marlmpc: multi-agent reinforcement learning with differentiable MPC actors (MA-AC-MPC) in JAX."
)


def _commands() -> dict[str, Callable[..., object]]:
    """Subcommand name -> function; tyro turns each signature into its options."""
    return {}


def main(argv: list[str] | None = None) -> None:
    """Entry point of the ``marlmpc`` console script."""
    args = list(sys.argv[1:] if argv is None else argv)
    if args[:1] in (["--version"], ["-V"]):
        print(f"marlmpc {__version__}")
        return
    commands = _commands()
    if not commands or not args or args[:1] in (["-h"], ["--help"]):
        _print_help(commands)
        if args and args[0] not in ("-h", "--help"):
            sys.exit(f"marlmpc: unknown command {args[0]!r}")
        return
    import tyro

    tyro.extras.subcommand_cli_from_dict(commands, args=args, description=_DESCRIPTION)


def _print_help(commands: dict[str, Callable[..., object]]) -> None:
    lines = [f"usage: marlmpc [-h] [--version] {{{','.join(commands)}}} ...", "", _DESCRIPTION]
    lines += ["", "options:", "  -h, --help     show this message and exit"]
    lines += ["  --version, -V  print the version and exit"]
    if commands:
        lines += ["", "commands:"]
        for name, fn in commands.items():
            summary = (fn.__doc__ or "").strip().splitlines()[0] if fn.__doc__ else ""
            lines.append(f"  {name:<14} {summary}")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
