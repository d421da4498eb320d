"""The MLP Gaussian actor, the critic and the Gaussian helpers."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from marlmpc.policies import Critic, MLPActor, gaussian_entropy, gaussian_log_prob, mlp_init


@pytest.mark.parametrize("hidden", [(256, 256), (512, 512), (512, 512, 512)])
def test_mlp_actor_sizes_and_learned_log_std(hidden):
    actor = MLPActor(obs_dim=52, act_dim=4, hidden=hidden, log_std_init=-0.7)
    params = actor.init(jax.random.key(0))
    widths = [layer["w"].shape for layer in params["net"]["layers"]]
    assert widths == list(zip((52, *hidden), (*hidden, 4), strict=True))
    np.testing.assert_allclose(params["log_std"], np.full(4, -0.7))
    out = actor(params, jnp.ones((5, 52)), jnp.zeros((5, 12)), actor.cold_start(5))
    assert out.mean.shape == (5, 4) and out.converged.all()

    # The log-std is a parameter: the log-prob's gradient reaches it.
    def log_prob(p):
        mean = actor(p, jnp.ones((5, 52)), None, ()).mean
        return gaussian_log_prob(mean, p["log_std"], jnp.zeros((5, 4))).sum()

    g = jax.grad(log_prob)(params)
    assert np.all(np.abs(np.asarray(g["log_std"])) > 0)


def test_gaussian_log_prob_and_entropy_match_closed_form():
    rng = np.random.default_rng(0)
    mean, a = rng.normal(size=(7, 3)), rng.normal(size=(7, 3))
    log_std = np.array([-1.0, 0.0, 0.5])
    std = np.exp(log_std)
    expected = np.sum(-0.5 * ((a - mean) / std) ** 2 - np.log(std * np.sqrt(2 * np.pi)), -1)
    np.testing.assert_allclose(gaussian_log_prob(mean, log_std, a), expected, rtol=1e-5)
    ent = np.sum(0.5 * np.log(2 * np.pi * np.e * std**2))
    np.testing.assert_allclose(
        gaussian_entropy(jnp.asarray(log_std), (7,)), np.full(7, ent), rtol=1e-5
    )


def test_critic_and_bad_sizes():
    critic = Critic(state_dim=24, hidden=(64, 64))
    v = critic(critic.init(jax.random.key(1)), jnp.ones((9, 24)))
    assert v.shape == (9,)
    with pytest.raises(ValueError, match="MLP sizes"):
        mlp_init(jax.random.key(0), (3, 0, 2))


def test_discrete_mlp_actor_is_a_categorical_over_one_hot_actions():
    from marlmpc.policies import distributions

    actor = MLPActor(obs_dim=6, act_dim=5, hidden=(16,), discrete=True)
    params = actor.init(jax.random.key(0))
    assert set(params) == {"net"}  # no log-std to train
    params["net"]["layers"][-1]["b"] = jnp.array([0.0, 1.0, 2.0, -1.0, 0.5])
    out = actor(params, jnp.zeros((4, 6)), None, ())
    assert out.discrete and out.mean.shape == (4, 5)
    logits = np.asarray(out.mean)
    p = np.exp(logits) / np.exp(logits).sum(-1, keepdims=True)
    mode = distributions.sample(out, jax.random.key(1), deterministic=True)
    np.testing.assert_array_equal(mode, np.eye(5)[[2, 2, 2, 2]])
    np.testing.assert_allclose(distributions.log_prob(out, mode), np.log(p[:, 2]), rtol=1e-5)
    np.testing.assert_allclose(distributions.entropy(out), -(p * np.log(p)).sum(-1), rtol=1e-5)
    # Draws are one-hot with the categorical's frequencies.
    big = out.replace(mean=jnp.broadcast_to(out.mean[:1], (20000, 5)))
    draws = np.asarray(distributions.sample(big, jax.random.key(2)))
    assert np.all(draws.sum(-1) == 1)
    np.testing.assert_allclose(draws.mean(0), p[0], atol=0.01)


def test_tanh_mean_bounds_the_mlp_output_and_the_presets_choose_it():
    from marlmpc.mappo import learners
    from marlmpc.mappo.presets import load_preset

    linear = MLPActor(obs_dim=3, act_dim=2, hidden=(8,))
    bounded = MLPActor(obs_dim=3, act_dim=2, hidden=(8,), tanh_mean=True)
    params = linear.init(jax.random.key(0))
    params["net"]["layers"][-1]["b"] = jnp.array([3.0, -0.2])  # one mean past the box
    obs = jnp.zeros((4, 3))
    raw = np.asarray(linear(params, obs, None, ()).mean)
    np.testing.assert_allclose(raw[:, 0], 3.0, rtol=1e-3)
    np.testing.assert_allclose(bounded(params, obs, None, ()).mean, np.tanh(raw), rtol=1e-6)
    with pytest.raises(ValueError, match="discrete"):
        MLPActor(obs_dim=3, act_dim=2, discrete=True, tanh_mean=True)

    # The paper's MLP presets bound the mean, as the authors' MLP policies (Table 4 sizes).
    for name, critic in [
        ("pursuit_evasion_mlp_256x2", (256, 256)),
        ("pursuit_evasion_mlp_512x2", (512, 512)),
        ("pursuit_evasion_mlp_512x3", (512, 512)),
        ("landing_mlp", (256, 256)),
    ]:
        config = load_preset(name)
        assert config.actor.mlp_mean == "tanh" and tuple(config.critic.hidden) == critic, name
    # An MPC actor bounds its own mean; a value outside the choices is named.
    mpc = dataclasses.replace(load_preset("pursuit_evasion_mpc").actor, mlp_mean="tanh")
    with pytest.raises(ValueError, match="mlp_mean is a setting of MLP actors"):
        learners.make_actor(mpc, None)
    with pytest.raises(ValueError, match="'tnah' is not one of 'linear', 'tanh'"):
        load_preset("landing_mlp", {"actor": {"mlp_mean": "tnah"}})
