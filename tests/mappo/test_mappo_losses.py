"""The joint loss against a hand computation, and the pooled update of a shared actor."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from toy_env import ToyEnv, toy_config

from marlmpc.mappo.trainer import MAPPO
from marlmpc.mappo.update import Batch, joint_loss, update

B = 12


def _np_mlp(p, x):
    layers = p["layers"]
    for layer in layers[:-1]:
        x = np.maximum(x @ np.asarray(layer["w"]) + np.asarray(layer["b"]), 0.0)
    return x @ np.asarray(layers[-1]["w"]) + np.asarray(layers[-1]["b"])


@pytest.fixture(scope="module")
def setup():
    env = ToyEnv(n_worlds=8)
    algo = MAPPO(env, toy_config())
    params = algo.init().params
    rng = np.random.default_rng(0)
    f = lambda *s: jnp.asarray(rng.normal(size=s), jnp.float32)  # noqa: E731
    agents = env.agents
    valid = {a: jnp.asarray(rng.random(B) < 0.7) for a in agents}
    batch = Batch(
        obs={a: f(B, 11) for a in agents},
        mpc_x0={a: f(B, 6) for a in agents},
        warm={a: () for a in agents},
        action={a: f(B, 3) for a in agents},
        log_prob={a: f(B) - 3.0 for a in agents},
        advantage={a: f(B) for a in agents},
        returns={a: f(B) for a in agents},
        value={a: f(B) for a in agents},
        valid=valid,
        global_state=f(B, env.state_dim),
    )
    return env, algo, params, batch


def _hand_loss(env, algo, params, batch, cfg):
    total = 0.0
    for group in env.policy_groups:
        name = "+".join(group)
        p_actor, p_critic = params[name]["actor"], params[name]["critic"]
        log_std = np.asarray(p_actor["log_std"])
        group_sum = 0.0
        for i, a in enumerate(group):
            m = np.asarray(batch.valid[a])
            mean = _np_mlp(p_actor["net"], np.asarray(batch.obs[a]))
            act = np.asarray(batch.action[a])
            logp = np.sum(
                -0.5 * ((act - mean) / np.exp(log_std)) ** 2 - log_std - 0.5 * np.log(2 * np.pi), -1
            )
            ratio = np.exp(logp - np.asarray(batch.log_prob[a]))
            adv = np.asarray(batch.advantage[a])
            surr = np.minimum(ratio * adv, np.clip(ratio, 0.8, 1.2) * adv)
            l_clip = -surr[m].mean()
            per_dim = 0.5 + 0.5 * np.log(2 * np.pi) + log_std
            # skrl (<= 2.0, the authors' runs): the mean over samples and action dimensions.
            entropy = per_dim.mean() if cfg.entropy_reduction == "mean" else per_dim.sum()
            l_actor = l_clip + cfg.entropy_coef * (-entropy)
            one_hot = np.zeros((B, len(group)))
            one_hot[:, i] = 1.0
            v = _np_mlp(p_critic, np.concatenate([np.asarray(batch.global_state), one_hot], -1))[
                :, 0
            ]
            v_old = np.asarray(batch.value[a])
            v_clip = v_old + np.clip(v - v_old, -0.2, 0.2)
            l_critic = ((v_clip - np.asarray(batch.returns[a])) ** 2)[m].mean()
            group_sum += l_actor + cfg.value_coef * l_critic
        total += group_sum / len(group)
    return total


@pytest.mark.parametrize("reduction", ["mean", "sum"])
def test_joint_loss_matches_hand_computation(setup, reduction):
    env, algo, params, batch = setup
    cfg = dataclasses.replace(algo.config.ppo, entropy_coef=0.5, entropy_reduction=reduction)
    loss, diag = joint_loss(params, batch, algo.learners, cfg)
    np.testing.assert_allclose(float(loss), _hand_loss(env, algo, params, batch, cfg), rtol=2e-5)
    assert set(diag) >= {"policy_loss", "value_loss", "entropy", "approx_kl", "clip_fraction"}


def test_entropy_mean_weighs_a_gaussian_actor_by_its_action_dimension(setup):
    """The published per-dimension mean is 1/act_dim of the joint entropy's bonus (3 here);
    the logged entropy stays the joint one."""
    env, algo, params, batch = setup
    base = dataclasses.replace(algo.config.ppo, entropy_coef=0.0)
    losses, logged = {}, {}
    for reduction in ("mean", "sum"):
        cfg = dataclasses.replace(base, entropy_coef=0.5, entropy_reduction=reduction)
        loss, diag = joint_loss(params, batch, algo.learners, cfg)
        losses[reduction] = float(loss)
        logged[reduction] = float(diag["entropy"])
    no_bonus = float(joint_loss(params, batch, algo.learners, base)[0])
    act_dim = batch.action["a_0"].shape[-1]
    np.testing.assert_allclose(
        losses["sum"] - no_bonus, act_dim * (losses["mean"] - no_bonus), rtol=1e-4
    )
    assert logged["mean"] == pytest.approx(logged["sum"])


def test_dead_samples_do_not_enter_the_loss(setup):
    env, algo, params, batch = setup
    loss = joint_loss(params, batch, algo.learners, algo.config.ppo)[0]
    # Changing an invalid sample's data changes nothing.
    a = "a_0"
    dead = int(np.flatnonzero(~np.asarray(batch.valid[a]))[0])
    obs = batch.obs[a].at[dead].set(100.0)
    adv = batch.advantage[a].at[dead].set(-50.0)
    changed = batch.replace(obs={**batch.obs, a: obs}, advantage={**batch.advantage, a: adv})
    loss2 = joint_loss(params, changed, algo.learners, algo.config.ppo)[0]
    assert float(loss2) == pytest.approx(float(loss), rel=1e-6)


def test_shared_actor_gets_one_pooled_update(setup):
    env, algo, params, batch = setup
    learners, cfg = algo.learners, algo.config.ppo
    assert learners.names == ("a_0+a_1", "b")  # one parameter set for the two a_ agents
    grad = lambda bt: jax.grad(lambda p: joint_loss(p, bt, learners, cfg)[0])(params)  # noqa: E731
    none = jnp.zeros((B,), bool)
    only_0 = batch.replace(valid={**batch.valid, "a_1": none})
    only_1 = batch.replace(valid={**batch.valid, "a_0": none})
    g, g0, g1 = grad(batch), grad(only_0), grad(only_1)
    shared = lambda t: t["a_0+a_1"]["actor"]["net"]["layers"][0]["w"]  # noqa: E731
    # The shared actor's gradient is the sum of both agents' halves (loss averaged over them).
    np.testing.assert_allclose(shared(g), shared(g0) + shared(g1), rtol=1e-4, atol=1e-7)
    assert float(jnp.abs(shared(g0)).max()) > 0 and float(jnp.abs(shared(g1)).max()) > 0
    # One optimizer per group, stepped once per minibatch (not once per agent).
    state = algo.init()
    _, opt, _ = update(
        params, state.opt_state, batch, jax.random.key(0), learners, algo.optimizers, cfg
    )
    steps = cfg.epochs * cfg.minibatches
    for name in learners.names:
        counts = [x for x in jax.tree.leaves(opt[name]) if x.dtype == jnp.int32]
        assert [int(c) for c in counts] == [steps]
