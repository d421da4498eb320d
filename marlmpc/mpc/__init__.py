"""marlmpc.mpc: a batched, differentiable MPC layer (condensed SQP / interior point in JAX)."""

from marlmpc.mpc.models import quadrotor_ocp, rover_ocp
from marlmpc.mpc.ocp import OCP, LSCost, Solution, SolverSettings
from marlmpc.mpc.solve import solve

__all__ = ["OCP", "LSCost", "Solution", "SolverSettings", "solve", "rover_ocp", "quadrotor_ocp"]
