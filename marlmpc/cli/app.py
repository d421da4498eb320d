"""The ``marlmpc`` entry point: global set-up, help, and dispatch to the subcommands of
``marlmpc.cli.commands``.

Set-up before any command computes: ``marlmpc.quiet``'s third-party filter (installed by
importing ``marlmpc``), checkpoint fallbacks shown as one ``marlmpc: warning:`` line, one
JAX CPU device per core (training splits its worlds over them), and JAX's persistent
compilation cache in the user's cache folder (``MARLMPC_JAX_CACHE``: another folder, or
``off``).
"""

from __future__ import annotations

import functools
import inspect
import io
import os
import re
import sys
import typing
import warnings
from pathlib import Path

from marlmpc import __version__

DESCRIPTION = (
    "marlmpc: multi-agent reinforcement learning with differentiable MPC actors (MA-AC-MPC) in JAX."
)

CACHE_VARIABLE = "MARLMPC_JAX_CACHE"

_GROUPS = {
    "train": "Train MAPPO: marlmpc train PRESET [--field value ...] | --config FILE.yaml"
    " | --resume RUN.",
    "bench": "Benchmarks: marlmpc bench inference RUN... (the paper's Table 4).",
}


def main(argv: list[str] | None = None) -> None:
    """Entry point of the ``marlmpc`` console script."""
    from marlmpc.cli import commands

    args = list(sys.argv[1:] if argv is None else argv)
    if args[:1] in (["--version"], ["-V"]):
        print(f"marlmpc {__version__}")
        return
    show_checkpoint_fallbacks()
    flat = commands.commands()
    names = ["quickstart", "train", *[n for n in flat if n != "quickstart"], "bench"]
    if not args or args[:1] in (["-h"], ["--help"]):
        print_help(names, flat)
        return
    if args[0] not in names:
        print_help(names, flat)
        sys.exit(f"marlmpc: unknown command {args[0]!r}")
    _set_up_jax()
    import tyro

    from marlmpc.cli import helptext

    helptext.install()

    if args[0] == "train":
        preset = next((a for a in args[1:] if not a.startswith("-")), "PRESET")
        hint = f"marlmpc train {preset} --help"
        parse(tyro.cli, _train(args[1:]), _train_args(args[1:]), "marlmpc train", hint)
    elif args[0] == "bench":
        tyro.extras.subcommand_cli_from_dict(
            commands.bench_commands(), args=args[1:], prog="marlmpc bench"
        )
    else:
        prog = f"marlmpc {args[0]}"
        parse(tyro.cli, flat[args[0]], args[1:], prog, f"{prog} --help")


def parse(cli, fn, args: list[str], prog: str, hint: str) -> None:
    """``cli(fn, args=args, prog=prog)`` (tyro), its parse errors as one line ending in
    where the options are listed (``hint``); help and the command's own output unchanged.

    tyro prints a parse error as a box on the console; while it parses, its output goes to
    a buffer, and the command, once called, writes to the real streams.
    """
    out, err, buffer, entered = sys.stdout, sys.stderr, io.StringIO(), []

    from marlmpc.cli.helptext import flat_args

    @functools.wraps(fn)
    def command(*a, **k):
        sys.stdout, sys.stderr = out, err
        entered.append(True)
        return fn(*a, **k)

    # tyro reads help from the docstring of the function it is given, resolving its hints
    # in that function's module: the wrapper carries both itself (no __wrapped__ to follow).
    command.__doc__ = flat_args(fn.__doc__)
    command.__annotations__ = typing.get_type_hints(fn, include_extras=True)
    command.__signature__ = inspect.signature(fn, eval_str=True)
    del command.__wrapped__

    sys.stdout = sys.stderr = buffer
    try:
        cli(command, args=args, prog=prog)
    except SystemExit as stop:
        if entered:
            raise
        sys.stdout, sys.stderr = out, err
        if not stop.code:  # --help
            out.write(buffer.getvalue())
            raise
        sys.exit(f"{prog}: {one_line(buffer.getvalue())}; see {hint}")
    finally:
        sys.stdout, sys.stderr = out, err
    if not entered:
        out.write(buffer.getvalue())


_BOX = re.compile(r"[│╭╮╰╯]")


def one_line(box: str) -> str:
    """tyro's error box as one sentence: its title, the lines of its first section and,
    where it has one, its first "Perhaps you meant" suggestion."""
    lines = [_BOX.sub("", line).strip() for line in box.splitlines()]
    lines = [line for line in lines if line]
    title = lines[0].strip("─- ") if lines else ""
    sections, current = [], []
    for line in lines[1:]:
        if set(line) <= {"─", "-"}:
            sections.append(current)
            current = []
        else:
            current.append(line)
    sections = [part for part in [*sections, current] if part]
    first = " ".join(sections[0]) if sections and sections[0] else title
    text = first if first.lower().startswith(title.lower()) else f"{title}: {first}"
    for section in sections[1:]:
        if section and section[0].startswith("Perhaps you meant") and len(section) > 1:
            text += f" (did you mean {section[1].split()[0]}?)"
            break
    return " ".join(text.split())


def _set_up_jax() -> None:
    """One JAX CPU device per core and the persistent compilation cache, before anything
    computes."""
    from marlmpc.mappo.sharding import cpu_devices_flag

    cpu_devices_flag()
    folder = compilation_cache_dir()
    if folder is not None:
        import jax

        folder.mkdir(parents=True, exist_ok=True)
        jax.config.update("jax_compilation_cache_dir", str(folder))
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)


def compilation_cache_dir() -> Path | None:
    """The CLI's JAX compilation cache: ``$MARLMPC_JAX_CACHE`` (``off``: none), else a
    folder set by JAX's own ``JAX_COMPILATION_CACHE_DIR`` (left to JAX: None), else
    ``$XDG_CACHE_HOME/marlmpc/jax`` (default ``~/.cache/marlmpc/jax``)."""
    chosen = os.environ.get(CACHE_VARIABLE)
    if chosen is not None:
        return None if chosen.strip().lower() in ("", "off", "0", "none") else Path(chosen)
    if os.environ.get("JAX_COMPILATION_CACHE_DIR"):
        return None
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "marlmpc" / "jax"


def _train(args: list[str]):
    """The ``train`` function for these arguments: the shipped presets, or the one of
    ``--config FILE``; exits naming an unknown preset or an unreadable file."""
    from marlmpc.cli.commands import train_command
    from marlmpc.mappo.presets import load_preset_file, preset_names

    file = _config_file(args)
    if file is not None:
        try:
            config = load_preset_file(Path(file))
        except (FileNotFoundError, ValueError, TypeError, KeyError) as e:
            sys.exit(f"marlmpc train: --config {file}: {e.args[0] if e.args else e}")
        return train_command({config.name: config}, required=True)
    wants_help = any(a in ("-h", "--help") for a in args)
    resumes = any(a.startswith("--resume") for a in args)
    names = preset_names()
    if not wants_help and not resumes and not any(a in names for a in args):
        # A word that is no option's value: "--force" and "--no-force" take none.
        words = [
            a
            for i, a in enumerate(args)
            if not a.startswith("-")
            and (
                i == 0
                or not args[i - 1].startswith("--")
                or "=" in args[i - 1]
                or args[i - 1] in ("--force", "--no-force")
            )
        ]
        if not words:
            sys.exit(
                "marlmpc train: name a preset (" + ", ".join(names) + "), --config or --resume"
            )
        sys.exit(f"marlmpc train: unknown preset {words[0]!r}; presets: " + ", ".join(names))
    return train_command(required=not resumes)


def _config_file(args: list[str]) -> str | None:
    for i, a in enumerate(args):
        if a == "--config":
            if i + 1 >= len(args):
                sys.exit("marlmpc train: --config needs a YAML file")
            return args[i + 1]
        if a.startswith("--config="):
            return a.split("=", 1)[1]
    return None


def _train_args(args: list[str]) -> list[str]:
    """``train``'s arguments for tyro: ``--config FILE`` becomes the file's preset name."""
    from marlmpc.mappo.presets import load_preset_file

    file = _config_file(args)
    if file is None:
        return args
    rest, skip = [], False
    for a in args:
        if skip or a == "--config" or a.startswith("--config="):
            skip = a == "--config"
            continue
        rest.append(a)
    return [load_preset_file(Path(file)).name, *rest]


def print_help(names: list[str], flat: dict) -> None:
    lines = [f"usage: marlmpc [-h] [--version] {{{','.join(names)}}} ...", "", DESCRIPTION]
    lines += ["", "options:", "  -h, --help     show this message and exit"]
    lines += ["  --version, -V  print the version and exit", "", "commands:"]
    for name in names:
        fn = flat.get(name)
        summary = _GROUPS.get(name) or (fn.__doc__ or "").strip().splitlines()[0]
        lines.append(f"  {name:<14} {summary}")
    print("\n".join(lines))


_python_show_warning = warnings.showwarning


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """Checkpoint fallbacks as one ``marlmpc: warning:`` line; other warnings as Python's."""
    module = sys.modules.get("marlmpc.mappo.checkpoint")
    if module is not None and issubclass(category, module.CheckpointFallback):
        print(f"marlmpc: warning: {message}", file=sys.stderr if file is None else file)
        return
    _python_show_warning(message, category, filename, lineno, file, line)


_show_warning._marlmpc = True  # type: ignore[attr-defined]


def show_checkpoint_fallbacks() -> None:
    """Route warnings through ``_show_warning`` for the rest of the process (idempotent)."""
    if not getattr(warnings.showwarning, "_marlmpc", False):
        warnings.showwarning = _show_warning
