"""Actors and critics. ``MLPActor`` and ``Critic`` load here; ``marlmpc.policies.mpc_actor``
(the MPC actor) is imported on demand, since it pulls in the MPC layer."""

from marlmpc.policies.actors import ActorOutput, Critic, MLPActor
from marlmpc.policies.networks import gaussian_entropy, gaussian_log_prob, mlp_apply, mlp_init

__all__ = [
    "ActorOutput",
    "Critic",
    "MLPActor",
    "gaussian_entropy",
    "gaussian_log_prob",
    "mlp_apply",
    "mlp_init",
]
