"""marlmpc: multi-agent actor-critic model predictive control (MA-AC-MPC) in JAX.

Subpackages, data flowing one way:
``dynamics`` -> ``mpc`` -> ``policies`` -> ``envs`` -> ``mappo`` -> ``eval`` / ``viz`` / ``cli``.

Importing ``marlmpc`` is cheap: JAX, crazyflow and the rest load only when a subpackage
that needs them is imported.
"""

__version__ = "0.1.0"

__all__ = ["__version__"]
