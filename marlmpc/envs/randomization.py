"""Per-world draws of drone mass, inertia and disturbances from curriculum sigmas.

Every draw is Gaussian around the nominal value, one value per world and drone, drawn at
reset and held for the whole episode (disturbances are constant world-frame force/torque
offsets, the way crazyflow applies them). Sigmas are arrays, so they can come from a
curriculum row under ``jit``; a sigma of zero reproduces the nominal value exactly.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

Array = jax.Array

MIN_MASS_FRACTION = 0.5
"""Mass and inertia draws are clipped to at least this fraction of nominal (no unphysical
tails)."""


@struct.dataclass
class PhysicsDraw:
    """One episode's physical parameters, shapes for N worlds and M drones.

    Attributes:
        mass: (N, M) kg.
        inertia: (N, M, 3) diagonal of J in kg m^2.
        force: (N, M, 3) constant disturbance force in N, world frame.
        torque: (N, M, 3) constant disturbance torque in N m, world frame.
    """

    mass: Array
    inertia: Array
    force: Array
    torque: Array


def draw_physics(
    key: Array,
    n_worlds: int,
    n_drones: int,
    nominal_mass: float,
    nominal_inertia: Array,
    sigma_mass: Array | float = 0.0,
    sigma_inertia: Array | float = 0.0,
    sigma_force: Array | float = 0.0,
    sigma_torque: Array | float = 0.0,
) -> PhysicsDraw:
    """Draw masses, inertias and disturbances for every world and drone.

    Args:
        key: PRNG key.
        nominal_mass: kg.
        nominal_inertia: (3,) diagonal of J, kg m^2.
        sigma_mass: std of the mass in kg (Table 2 lists grams: divide by 1000).
        sigma_inertia: std of each diagonal inertia entry in kg m^2 (Table 2: x 1e-6).
        sigma_force: std of each force component in N (Table 2 lists mN).
        sigma_torque: std of each torque component in N m (Table 2 lists uN m).
    """
    k_m, k_j, k_f, k_t = jax.random.split(key, 4)
    shape = (n_worlds, n_drones)
    inertia0 = jnp.asarray(nominal_inertia, jnp.float32)
    mass = nominal_mass + sigma_mass * jax.random.normal(k_m, shape)
    inertia = inertia0 + sigma_inertia * jax.random.normal(k_j, shape + (3,))
    return PhysicsDraw(
        mass=jnp.maximum(mass, MIN_MASS_FRACTION * nominal_mass),
        inertia=jnp.maximum(inertia, MIN_MASS_FRACTION * inertia0),
        force=sigma_force * jax.random.normal(k_f, shape + (3,)),
        torque=sigma_torque * jax.random.normal(k_t, shape + (3,)),
    )
