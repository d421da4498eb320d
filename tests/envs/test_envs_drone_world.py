"""DroneWorld: hover at per-drone masses, masked resets, readers, persistent and white-noise
disturbances, bad input."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from marlmpc.envs import drone_world as dw

N, M = 3, 2


@pytest.fixture(scope="module")
def world():
    return dw.DroneWorld(N, M)


@pytest.fixture(scope="module")
def step(world):
    return jax.jit(world.step)


def _start(world, mass=None, inertia=None):
    pos = jnp.zeros((N, M, 3)).at[..., 2].set(1.0).at[:, 1, 0].set(1.0)
    return world.reset(world.init_data(), jnp.ones(N, bool), pos, mass, inertia), pos


def test_hover_thrust_holds_altitude_at_every_mass(world, step):
    mass = jnp.array([[0.0306, 0.0406], [0.0506, 0.0406], [0.0406, 0.0356]])
    data, pos = _start(world, mass)
    np.testing.assert_allclose(dw.mass(data), mass, rtol=1e-6)
    cmd = jnp.zeros((N, M, 4)).at[..., 3].set(mass * dw.GRAVITY)
    for _ in range(50):  # 1 s
        data = step(data, cmd)
    np.testing.assert_allclose(dw.position(data), pos, atol=5e-3)
    np.testing.assert_allclose(dw.velocity(data), 0.0, atol=5e-3)


def test_rotors_start_at_hover_rpm(world):
    data, _ = _start(world)
    rpm = data.states.rotor_vel
    p = np.asarray(world._rpm2thrust)
    thrust = p[0] + p[1] * rpm + p[2] * rpm**2
    np.testing.assert_allclose(thrust.sum(-1), world.nominal_mass * dw.GRAVITY, rtol=1e-4)


def test_masked_reset_leaves_other_worlds_alone(world, step):
    data, pos = _start(world)
    cmd = jnp.zeros((N, M, 4)).at[..., 0].set(0.2).at[..., 3].set(0.5)
    for _ in range(5):
        data = step(data, cmd)
    moved = data
    new_pos = pos + 2.0
    new_mass = jnp.full((N, M), 0.05)
    mask = jnp.array([True, False, True])
    data = world.reset(moved, mask, new_pos, new_mass)
    np.testing.assert_allclose(dw.position(data)[1], dw.position(moved)[1])
    np.testing.assert_allclose(dw.velocity(data)[1], dw.velocity(moved)[1])
    np.testing.assert_allclose(dw.mass(data)[1], world.nominal_mass, rtol=1e-6)
    np.testing.assert_allclose(dw.position(data)[np.array([0, 2])], new_pos[np.array([0, 2])])
    np.testing.assert_allclose(dw.velocity(data)[np.array([0, 2])], 0.0)
    np.testing.assert_allclose(dw.mass(data)[np.array([0, 2])], 0.05, rtol=1e-6)
    np.testing.assert_allclose(dw.euler_rpy(data)[np.array([0, 2])], 0.0, atol=1e-6)
    assert int(data.core.steps[0, 0]) == 0 and int(data.core.steps[1, 0]) == 5 * 10


def test_roll_command_tilts_the_drone_and_readers_agree(world, step):
    data, _ = _start(world)
    cmd = jnp.zeros((N, M, 4)).at[..., 3].set(world.nominal_mass * dw.GRAVITY)
    cmd = cmd.at[0, :, 0].set(0.2).at[1, :, 1].set(0.2)
    for _ in range(25):
        data = step(data, cmd)
    rpy = dw.euler_rpy(data)
    assert 0.1 < float(rpy[0, 0, 0]) < 0.3 and 0.1 < float(rpy[1, 0, 1]) < 0.3
    # Positive roll tilts thrust towards -y, positive pitch towards +x.
    assert float(dw.velocity(data)[0, 0, 1]) < -0.1 and float(dw.velocity(data)[1, 0, 0]) > 0.1
    rot = dw.rotation_matrix(data)
    np.testing.assert_allclose(
        rot @ jnp.swapaxes(rot, -1, -2), np.broadcast_to(np.eye(3), rot.shape), atol=1e-5
    )
    x = dw.mpc_state(data)
    assert x.shape == (N, M, 12)
    np.testing.assert_allclose(x[..., 0:3], dw.position(data))
    np.testing.assert_allclose(x[..., 3:6], rpy)
    np.testing.assert_allclose(x[..., 6:9], dw.velocity(data))


def test_rpy_conversions_on_known_rotation():
    rpy = jnp.array([0.3, -0.2, 1.1])
    cr, sr, cp, sp, cy, sy = (f(a) for a in rpy for f in (jnp.cos, jnp.sin))
    rx = jnp.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = jnp.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = jnp.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    rot = rz @ ry @ rx
    np.testing.assert_allclose(dw.matrix_to_rpy(rot), rpy, atol=1e-6)
    # Quaternion of the same rotation (scalar last) through the matrix reader.
    w = jnp.sqrt(1 + jnp.trace(rot)) / 2
    q = jnp.array(
        [
            (rot[2, 1] - rot[1, 2]) / (4 * w),
            (rot[0, 2] - rot[2, 0]) / (4 * w),
            (rot[1, 0] - rot[0, 1]) / (4 * w),
            w,
        ]
    )
    np.testing.assert_allclose(dw.quat_to_matrix(q), rot, atol=1e-6)
    # Euler rates: omega = rate of roll only at zero pitch/roll maps one to one.
    np.testing.assert_allclose(
        dw.body_rates_to_rpy_rates(jnp.zeros(3), jnp.array([0.5, -0.2, 0.1])),
        [0.5, -0.2, 0.1],
        atol=1e-7,
    )


def test_disturbance_force_accelerates_as_f_over_m(world, step):
    data, _ = _start(world)
    force = jnp.zeros((N, M, 3)).at[..., 0].set(5e-3)
    data = dw.set_disturbance(data, force, jnp.zeros((N, M, 3)))
    cmd = jnp.zeros((N, M, 4)).at[..., 3].set(world.nominal_mass * dw.GRAVITY)
    for _ in range(10):  # 0.2 s
        data = step(data, cmd)
    expected = 5e-3 / world.nominal_mass * 0.2
    np.testing.assert_allclose(dw.velocity(data)[..., 0], expected, rtol=0.1)


def test_white_noise_disturbance_is_drawn_at_every_physics_substep():
    n = 256
    world = dw.DroneWorld(n, 1)
    pos = jnp.zeros((n, 1, 3)).at[..., 2].set(1.0)
    data = world.reset(world.init_data(), jnp.ones(n, bool), pos)
    cmd = jnp.zeros((n, 1, 4)).at[..., 3].set(world.nominal_mass * dw.GRAVITY)
    step = jax.jit(world.step)
    sigma = 5e-3
    calm = step(data, cmd)
    noisy = step(data, cmd, jax.random.key(0), sigma, 0.0)
    # The last substep's draw is left in the state: per drone and axis N(0, sigma^2).
    assert float(jnp.std(noisy.states.force)) == pytest.approx(sigma, rel=0.1)
    np.testing.assert_allclose(noisy.states.torque, 0.0)
    # Ten independent 2 ms impulses: dv std = sigma / m * h * sqrt(10) (a force held for the
    # whole 20 ms step would give sqrt(10) times more).
    dv = np.asarray(dw.velocity(noisy) - dw.velocity(calm))
    h = 1.0 / world.sim_freq
    want = sigma / world.nominal_mass * h * np.sqrt(world.n_substeps)
    assert float(np.std(dv)) == pytest.approx(want, rel=0.15)
    assert float(np.std(dv)) < 0.5 * sigma / world.nominal_mass * world.dt
    # Same key, same noise; zero stds reproduce the undisturbed step.
    again = step(data, cmd, jax.random.key(0), sigma, 0.0)
    np.testing.assert_array_equal(dw.velocity(again), dw.velocity(noisy))
    quiet = step(data, cmd, jax.random.key(0), 0.0, 0.0)
    np.testing.assert_allclose(dw.velocity(quiet), dw.velocity(calm), atol=1e-7)
    torqued = step(data, cmd, jax.random.key(1), 0.0, 50e-6)
    assert float(jnp.std(torqued.states.torque)) == pytest.approx(50e-6, rel=0.1)
    assert float(jnp.abs(dw.body_rates(torqued)).max()) > 1e-3


def test_ground_check_and_freeze(world):
    data, _ = _start(world)
    pos = dw.position(data).at[0, 1, 2].set(0.05)
    low = data.replace(states=data.states.replace(pos=pos))
    hit = dw.below_ground(low)
    assert hit.shape == (N, M) and bool(hit[0, 1]) and int(hit.sum()) == 1
    moved = data.replace(states=data.states.replace(pos=pos + 1.0, vel=jnp.ones((N, M, 3))))
    frozen = jnp.zeros((N, M), bool).at[2, 0].set(True)
    out = dw.freeze(moved, frozen, low)
    np.testing.assert_allclose(dw.position(out)[2, 0], pos[2, 0])
    np.testing.assert_allclose(dw.velocity(out)[2, 0], 0.0)
    np.testing.assert_allclose(dw.position(out)[0, 0], pos[0, 0] + 1.0)


def test_bad_input_raises_naming_the_problem(world):
    data = world.init_data()
    with pytest.raises(ValueError, match="pos has shape"):
        world.reset(data, jnp.ones(N, bool), jnp.zeros((N, 3)))
    with pytest.raises(ValueError, match="mass has shape"):
        world.reset(data, jnp.ones(N, bool), jnp.zeros((N, M, 3)), jnp.ones(N))
    with pytest.raises(ValueError, match="cmd has shape"):
        world.step(data, jnp.zeros((N, M, 3)))
    with pytest.raises(ValueError, match="multiple"):
        dw.DroneWorld(1, 1, control_freq=30)
