"""Problem, cost, settings and solution types of the MPC layer.

The optimal control problem over the horizon N with controls u_0..u_{N-1} is

    min  0.5 sum_{k<N} ||y_k - yref_k||^2_{W_k} + 0.5 ||x_N - yref_N||^2_{W_N} + rho sum t
    s.t. x_{k+1} = RK4(f, x_k, u_k, dt),  x_0 given,
         u_lower <= u_k <= u_upper,  lg <= C x_k + D u_k <= ug,  h(x_k, u_k) <= 0,
         soft(x_k, x_{k+1}, u_k, p, k) <= t_k 1,  0 <= t_k <= soft_max  (k < N),

with y_k = [x_k, u_k] and diagonal weights. ``h`` are hard constraints; ``soft`` are soft
constraints with per-problem parameters p (an obstacle, a teammate, a pad) and one slack
t_k a stage, shared by the stage's soft rows (its largest violation), under the exact
penalty rho: where the hard problem is feasible and rho exceeds the sum of the
constraints' multipliers its solution is the soft one's with t = 0, and where it is not,
the soft problem still has a solution, with the least penalized violation. One slack a
stage, not one a row, keeps the condensed problem small: N (nu + 1) variables.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

Dynamics = Callable[[jax.Array, jax.Array], jax.Array]

_STAGE = jax.ShapeDtypeStruct((), jnp.int32)  # the stage index a soft constraint is given

HESSIAN_MODES = ("forward", "reverse", "stages")


@dataclasses.dataclass(frozen=True, eq=False)
class OCP:
    """A discretized optimal control problem; hashed by identity (a static jit argument).

    Attributes:
        dynamics: continuous dynamics f(x (nx,), u (nu,)) -> xdot (nx,), JAX-traceable.
        nx: state dimension.
        nu: control dimension.
        dt: RK4 step in s.
        horizon: N, number of control stages.
        u_lower: (nu,) finite lower input bounds.
        u_upper: (nu,) finite upper input bounds, > u_lower.
        C: (ng, nx) state part of the linear constraints, or None.
        D: (ng, nu) input part of the linear constraints, or None.
        lg: (ng,) lower bounds of C x + D u (entries may be -inf), or None.
        ug: (ng,) upper bounds of C x + D u (entries may be +inf), or None.
        h: nonlinear constraints h(x (nx,), u (nu,)) -> (nh,), feasible where <= 0, or None.
        soft: soft constraints soft(x_k (nx,), x_{k+1} (nx,), u_k (nu,), p (n_soft_params,),
            k (int32 scalar, the stage)) -> (ns,), feasible where <= 0, on every stage
            k < N, or None. Taking the state after the step lets a row bound the predicted
            states x_1..x_N, taking both lets it state a discrete-time barrier condition
            h(x_{k+1}) >= (1 - gamma) h(x_k), and the stage lets p describe something that
            moves over the horizon (a teammate at constant velocity: p_k = p + k dt v).
        n_soft_params: length of ``soft``'s parameter vector p (``solve``'s
            ``constraint_params``).
        soft_penalty: rho > 0, the penalty per unit of slack (cost units per constraint
            unit); it must exceed the constraints' multipliers for exactness.
        soft_max: upper bound of each slack (constraint units): a violation beyond it
            is not absorbed. It is also the slacks' scale in the solver: near the size of
            the violations that matter converges fastest (rover barrier rows in m^2: with
            0.1, 29 of 30 problems converged in a median 12 iterations; with 1.0, 12 of 30
            within 30 iterations, to the same controls).
        hessian: how the exact Lagrangian Hessian (the backward pass, and the forward
            solve's curvature with nonlinear rows) is differentiated: ``"forward"``
            (forward over forward), ``"reverse"`` (reverse over reverse) or ``"stages"``
            (the second-order chain rule through the rollout's evaluations of the
            dynamics: first-order passes and each evaluation's own curvature,
            ``condense.lagrangian_hessian``). The same matrix every way, to rounding;
            which is fastest depends on the model (``benchmarks/mpc_hessian.py``).
    """

    dynamics: Dynamics
    nx: int
    nu: int
    dt: float
    horizon: int
    u_lower: np.ndarray
    u_upper: np.ndarray
    C: np.ndarray | None = None
    D: np.ndarray | None = None
    lg: np.ndarray | None = None
    ug: np.ndarray | None = None
    h: Callable[[jax.Array, jax.Array], jax.Array] | None = None
    soft: Callable[[jax.Array, jax.Array, jax.Array, jax.Array], jax.Array] | None = None
    n_soft_params: int = 0
    soft_penalty: float = 100.0
    soft_max: float = 0.1
    hessian: str = "forward"

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        self._check_soft()
        if self.hessian not in HESSIAN_MODES:
            raise ValueError(f"hessian must be one of {HESSIAN_MODES}, got {self.hessian!r}")
        if self.nx < 1 or self.nu < 1 or self.horizon < 1:
            raise ValueError(
                f"nx, nu, horizon must be >= 1, got {self.nx}, {self.nu}, {self.horizon}"
            )
        if not self.dt > 0:
            raise ValueError(f"dt must be positive, got {self.dt}")
        lo = np.asarray(self.u_lower, np.float64).reshape(-1)
        hi = np.asarray(self.u_upper, np.float64).reshape(-1)
        if lo.shape != (self.nu,) or hi.shape != (self.nu,):
            raise ValueError(
                f"u_lower/u_upper must have shape ({self.nu},), got {lo.shape}, {hi.shape}"
            )
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(hi > lo)):
            raise ValueError(f"input bounds must be finite with u_upper > u_lower: {lo}, {hi}")
        set_(self, "u_lower", lo)
        set_(self, "u_upper", hi)
        given = [m is not None for m in (self.C, self.D, self.lg, self.ug)]
        if any(given):
            ng = None
            for name in ("C", "D", "lg", "ug"):
                if getattr(self, name) is not None:
                    ng = np.asarray(getattr(self, name)).shape[0]
                    break
            C = np.zeros((ng, self.nx)) if self.C is None else np.asarray(self.C, np.float64)
            D = np.zeros((ng, self.nu)) if self.D is None else np.asarray(self.D, np.float64)
            lg = np.full(ng, -np.inf) if self.lg is None else np.asarray(self.lg, np.float64)
            ug = np.full(ng, np.inf) if self.ug is None else np.asarray(self.ug, np.float64)
            if C.shape != (ng, self.nx) or D.shape != (ng, self.nu):
                raise ValueError(f"C, D must have shapes ({ng}, {self.nx}), ({ng}, {self.nu})")
            if lg.shape != (ng,) or ug.shape != (ng,) or np.any(lg > ug):
                raise ValueError(f"lg, ug must have shape ({ng},) with lg <= ug")
            for name, val in (("C", C), ("D", D), ("lg", lg), ("ug", ug)):
                set_(self, name, val)

    def _check_soft(self) -> None:
        """Raise naming the problem with an ill-posed soft-constraint specification."""
        if self.soft is None:
            if self.n_soft_params:
                raise ValueError("n_soft_params is set but the OCP has no soft constraints")
            return
        if not callable(self.soft):
            raise TypeError(f"soft must be callable, got {type(self.soft).__name__}")
        if self.n_soft_params < 0:
            raise ValueError(f"n_soft_params must be >= 0, got {self.n_soft_params}")
        if not (np.isfinite(self.soft_penalty) and self.soft_penalty > 0):
            raise ValueError(f"soft_penalty must be positive and finite, got {self.soft_penalty}")
        if not (np.isfinite(self.soft_max) and self.soft_max > 0):
            raise ValueError(f"soft_max must be positive and finite, got {self.soft_max}")
        x, u = jnp.zeros(self.nx), jnp.zeros(self.nu)
        try:
            out = jax.eval_shape(self.soft, x, x, u, jnp.zeros(self.n_soft_params), _STAGE)
        except Exception as e:  # the user's function, traced on the documented shapes
            raise ValueError(
                f"soft(x ({self.nx},), x_next ({self.nx},), u ({self.nu},), p"
                f" ({self.n_soft_params},), k) failed: {type(e).__name__}: {e}"
            ) from e
        if not hasattr(out, "shape") or len(out.shape) != 1 or out.shape[0] < 1:
            got = getattr(out, "shape", type(out).__name__)
            raise ValueError(f"soft must return a vector (ns,) with ns >= 1, got {got}")

    @functools.cached_property
    def n_soft(self) -> int:
        """ns, soft rows per stage (0 without soft constraints)."""
        if self.soft is None:
            return 0
        x, u = jnp.zeros(self.nx), jnp.zeros(self.nu)
        return jax.eval_shape(self.soft, x, x, u, jnp.zeros(self.n_soft_params), _STAGE).shape[0]

    @property
    def n_controls(self) -> int:
        """N * nu, the number of controls of the condensed problem."""
        return self.horizon * self.nu

    @property
    def n_vars(self) -> int:
        """N * nu controls, then one slack a stage with soft constraints: the condensed
        problem's decision variables."""
        return self.horizon * (self.nu + (self.soft is not None))


@dataclasses.dataclass(frozen=True)
class SolverSettings:
    """Fixed solver settings (static under jit).

    Attributes:
        iterations: most interior-point iterations, each relinearizing the dynamics and
            constraints (a static bound, so the solver is jittable and vmappable; the loop
            stops early once every problem of the batch has converged).
        tol: KKT tolerance (scaled problem); None picks 1e-8 (float64) or 1e-5 (float32).
        step_tol: bound on the Newton step (scaled controls, box = [-1, 1]); None picks
            1e-8 (float64) or 1e-4 (float32). A problem converges, and stops being
            updated, once both hold.
        backward_reg: relative regularization of active constraints in the backward solve;
            None picks 1e-6 (float64) or 1e-3 (float32): a stiffer penalty loses the
            free directions to rounding in the factorization.
        chunk: problems per chunk of the forward solve (None: the whole batch at once).
            A batch runs until its slowest problem has converged; chunks run one after
            another, each stopping at its own slowest problem (``marlmpc.mpc.chunking``).
        tail: once at most this many problems of a chunk still iterate, they go on as a
            batch of this size and the converged ones stop costing work (None: the whole
            chunk iterates to its slowest problem). The iterates are the same either way;
            measured in ``benchmarks/mpc.py``.
        exact_curvature: with nonlinear rows (h or soft), each iteration adds the positive
            part of the curvature Gauss-Newton drops (the exact Lagrangian Hessian, one
            second-order pass and an eigendecomposition a problem) and takes exact Newton
            steps near the solution. False keeps the Gauss-Newton Hessian alone, as without
            nonlinear rows: much cheaper, and enough where the dropped curvature is small
            (short horizons, small residuals; measured in ``benchmarks/mpc_soft.py``). The
            backward pass uses the exact Hessian either way.
    """

    iterations: int = 30
    tol: float | None = None
    step_tol: float | None = None
    backward_reg: float | None = None
    chunk: int | None = 256
    tail: int | None = 16
    exact_curvature: bool = True

    def tolerance(self, dtype: jnp.dtype) -> float:
        if self.tol is not None:
            return self.tol
        return 1e-8 if jnp.dtype(dtype) == jnp.float64 else 1e-5

    def step_tolerance(self, dtype: jnp.dtype) -> float:
        if self.step_tol is not None:
            return self.step_tol
        return 1e-8 if jnp.dtype(dtype) == jnp.float64 else 1e-4

    def regularization(self, dtype: jnp.dtype) -> float:
        if self.backward_reg is not None:
            return self.backward_reg
        return 1e-6 if jnp.dtype(dtype) == jnp.float64 else 1e-3


@struct.dataclass
class LSCost:
    """Diagonal least-squares tracking cost; ny = nx + nu.

    Attributes:
        yref: (..., ny) shared by all stages or (..., N, ny) stage-wise reference of [x, u].
        W: weights of the same shapes as yref (diagonal of W_k, >= 0).
        yref_N: (..., nx) terminal state reference.
        W_N: (..., nx) terminal weights (>= 0).
    """

    yref: jax.Array
    W: jax.Array
    yref_N: jax.Array
    W_N: jax.Array


@struct.dataclass
class Solution:
    """Solver output; batched over the leading axes of x0.

    Attributes:
        u: (..., N, nu) optimal controls (differentiable).
        x: (..., N+1, nx) predicted states, x[..., 0, :] = x0 (differentiable).
        converged: (...,) bool, KKT residual below the tolerance.
        kkt_residual: (...,) final scaled KKT residual (no gradient).
        iterations: (...,) int32, iterations taken before the problem converged.
        soft_violation: (...,) largest slack of the soft constraints (constraint units, no
            gradient): how far the solution violates them; zeros without soft constraints.
    """

    u: jax.Array
    x: jax.Array
    converged: jax.Array
    kkt_residual: jax.Array
    iterations: jax.Array
    soft_violation: jax.Array | None = None
