"""marlmpc: multi-agent actor-critic model predictive control (MA-AC-MPC) in JAX.

Subpackages, data flowing one way:
``dynamics`` -> ``mpc`` -> ``policies`` -> ``envs`` -> ``mappo`` -> ``eval`` / ``viz`` /
``deploy`` -> ``cli``; ``api`` is the library's front door (``make``, ``load_policy``,
``evaluate``, ``train``, ``list_policies``, here as ``marlmpc.<name>``; errors of one's
own input are ``marlmpc.errors.MarlmpcError``).

Importing ``marlmpc`` is cheap: JAX, crazyflow and the rest load only when a subpackage
that needs them is imported or a front-door function is called. Importing it installs
``marlmpc.quiet``'s filter of two third-party messages (standard library only).
"""

import os as _os

from marlmpc import errors  # noqa: F401 - marlmpc.errors.MarlmpcError, cheap
from marlmpc import quiet as _quiet

# crazyflow refuses to import once scipy is loaded without SCIPY_ARRAY_API=1 (and sets it
# itself); the MPC layer loads scipy through JAX without crazyflow, so that an env built
# after an MPC solve would fail. Set here, before either can be imported through marlmpc.
_os.environ.setdefault("SCIPY_ARRAY_API", "1")

__version__ = "0.1.0"

_quiet.install()

_API = ("make", "load_policy", "evaluate", "train", "list_policies", "Policy")

__all__ = ["__version__", *_API]


def __getattr__(name: str):
    if name in _API:
        from marlmpc import api

        return getattr(api, name)
    raise AttributeError(f"module 'marlmpc' has no attribute {name!r}")


def __dir__() -> list[str]:
    """The front door's names appear in ``dir(marlmpc)`` though they load on first use."""
    return sorted({*globals(), *_API})
