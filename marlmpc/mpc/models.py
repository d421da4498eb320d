"""OCP factories of the paper's MPC models (cached: equal arguments give the same object,
so jitted solvers compile once per model)."""

from __future__ import annotations

import functools

import numpy as np

from marlmpc.dynamics import quadrotor, rover
from marlmpc.dynamics.mecanum import X3, wheel_matrix
from marlmpc.mpc.ocp import OCP


@functools.cache
def rover_ocp(horizon: int = 2, dt: float = 0.02) -> OCP:
    """X3 rover (eq. x3_mpc_dynamics), bounds +-1 m/s, +-1 m/s, +-5 rad/s and the wheel limits
    -omega_max <= D_wheel u <= omega_max as the linear constraints (C = 0, D = D_wheel)."""
    low, high = rover.action_bounds()
    d_wheel = wheel_matrix(X3)
    limit = np.full(d_wheel.shape[0], X3.omega_max)
    return OCP(
        dynamics=rover.rover_dynamics(X3),
        nx=rover.NX,
        nu=rover.NU,
        dt=dt,
        horizon=horizon,
        u_lower=low,
        u_upper=high,
        C=np.zeros((d_wheel.shape[0], rover.NX)),
        D=d_wheel,
        lg=-limit,
        ug=limit,
    )


@functools.cache
def quadrotor_ocp(
    horizon: int = 2,
    dt: float = 0.02,
    mass: float = quadrotor.NOMINAL_MASS_KG,
    thrust_gain_state: bool = False,
) -> OCP:
    """crazyflow so_rpy (cf2x_T350 coefficients, given mass in kg) with the shared action
    bounds of ``marlmpc.dynamics.quadrotor.action_bounds``; with ``thrust_gain_state`` the
    13-state model whose last state scales the thrust (``so_rpy_adaptive_dynamics``).

    Its exact Hessian is taken by stages (``OCP.hessian``, ``condense.lagrangian_hessian``):
    for the rotation's many nonlinear terms reverse over reverse is 3x faster than forward
    over forward, and by stages 1.2x faster again (a solve with its sensitivities: 1.4x,
    then 1.08x; ``benchmarks/mpc_hessian.py``); the rover keeps forward over forward,
    the fastest for its few nonlinear terms."""
    low, high = quadrotor.action_bounds(mass)
    params = quadrotor.so_rpy_params(mass)
    if thrust_gain_state:
        dynamics, nx = quadrotor.so_rpy_adaptive_dynamics(params), quadrotor.NX_ADAPTIVE
    else:
        dynamics, nx = quadrotor.so_rpy_dynamics(params), quadrotor.NX
    return OCP(
        dynamics=dynamics,
        nx=nx,
        nu=quadrotor.NU,
        dt=dt,
        horizon=horizon,
        u_lower=low,
        u_upper=high,
        hessian="stages",
    )
