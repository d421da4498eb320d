"""GAE against a plain Python loop, with deaths (bootstrap cut-off) and time limits."""

import numpy as np
import pytest
from toy_env import ToyEnv, toy_config

from marlmpc.mappo.gae import gae


def reference_gae(reward, value, last_value, valid, cont, boot, gamma, lam):
    T, W = reward.shape
    adv = np.zeros((T, W))
    for w in range(W):
        running = 0.0
        for t in reversed(range(T)):
            if not valid[t, w]:
                running = 0.0
                continue
            nxt = value[t + 1, w] if t + 1 < T else last_value[w]
            if cont[t, w]:
                delta = reward[t, w] + gamma * nxt - value[t, w]
                running = delta + gamma * lam * running
            else:  # died, episode ended, or time limit (bootstrapped from the final state)
                delta = reward[t, w] + gamma * boot[t, w] - value[t, w]
                running = delta
            adv[t, w] = running
    return adv


def _episodes(rng, T, W):
    """valid / cont / boot for random lives: deaths, episode ends and timeouts."""
    valid = np.zeros((T, W), bool)
    cont = np.zeros((T, W), bool)
    boot = np.zeros((T, W))
    for w in range(W):
        t = 0
        while t < T:
            life = rng.integers(1, 7)
            dead_after = rng.integers(0, 4)  # steps spent dead before the episode ends
            end = min(t + life, T)
            valid[t:end, w] = True
            cont[t : end - 1, w] = True
            if end - t == life and rng.random() < 0.5 and dead_after == 0:
                boot[end - 1, w] = rng.normal()  # time limit with the agent alive
            elif end - t < life:  # the rollout ends while alive: continues past the window
                cont[end - 1, w] = True
            t = end + dead_after
    return valid, cont, boot


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_gae_matches_python_loop(seed):
    rng = np.random.default_rng(seed)
    T, W = 23, 6
    reward, value = rng.normal(size=(T, W)), rng.normal(size=(T, W))
    last = rng.normal(size=W)
    valid, cont, boot = _episodes(rng, T, W)
    assert (~valid).any() and (boot != 0).any() and (valid & ~cont).any()
    adv, ret = gae(reward, value, last, valid, cont, boot, 0.99, 0.95)
    expected = reference_gae(reward, value, last, valid, cont, boot, 0.99, 0.95)
    np.testing.assert_allclose(np.asarray(adv), expected, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(np.asarray(ret), expected + value, rtol=1e-5, atol=1e-5)
    assert np.all(np.asarray(adv)[~valid] == 0.0)


def test_single_agent_hand_values():
    # One world, 3 steps: alive, dies at t=1 (no bootstrap), dead at t=2.
    r = np.array([[1.0], [2.0], [5.0]])
    v = np.array([[0.5], [0.25], [9.0]])
    valid = np.array([[True], [True], [False]])
    cont = np.array([[True], [False], [False]])
    adv, _ = gae(r, v, np.array([7.0]), valid, cont, np.zeros((3, 1)), 0.9, 0.5)
    a1 = 2.0 - 0.25
    a0 = 1.0 + 0.9 * 0.25 - 0.5 + 0.9 * 0.5 * a1
    np.testing.assert_allclose(np.asarray(adv)[:, 0], [a0, a1, 0.0], rtol=1e-6)


def test_rollout_flags_deaths_and_time_limits():
    """On the toy env: after an agent's death it is invalid until its episode resets, and
    a time limit with the agent alive stores V(final state) as its bootstrap."""
    import jax

    from marlmpc.mappo.rollout import rollout
    from marlmpc.mappo.trainer import MAPPO

    env = ToyEnv(n_worlds=8, max_steps=6, goal_radius=0.3)  # agents often finish early
    algo = MAPPO(env, toy_config())
    ts = algo.init()
    scales = {n: (s.mean, s.std) for n, s in ts.value_stats.items()}
    _, tr = jax.jit(lambda c, k: rollout(env, algo.learners, ts.params, scales, c, k, 30))(
        ts.carry, jax.random.key(3)
    )
    done = np.asarray(tr.episode_done)
    length = np.asarray(tr.episode_length)
    assert done.any() and length[done].max() == 6
    timeout = done & (length == 6)
    n_boot = n_died = 0
    for a in env.agents:
        valid, cont, boot = (np.asarray(getattr(tr, f)[a]) for f in ("valid", "cont", "boot"))
        assert not (cont & ~valid).any()
        assert not cont[done].any()  # no chain across an episode boundary
        # valid now and next step without continuing is only possible across an episode end
        assert not (valid[:-1] & valid[1:] & ~cont[:-1] & ~done[:-1]).any()
        # a death mid-episode leaves the agent invalid for the next step
        died = valid[:-1] & ~cont[:-1] & ~done[:-1]
        assert not valid[1:][died].any()
        n_died += int(died.sum())
        # bootstrap values only at time limits
        assert (boot[~(timeout & valid)] == 0).all()
        n_boot += int((boot != 0).sum())
    assert n_boot > 0 and n_died > 0
