"""Tuning the drone state estimator of the transfer world (``marlmpc.envs.landing.estimator``)
on recorded landings: its position and velocity errors at the noise of ``TransferConfig()``
for several assumed accelerometer noises (the filter's one tuning ratio).

Records the true drone positions and velocities of a run's deterministic level-L landings
(nominal world), makes the transfer world's measurements from them (position noise,
accelerometer noise on each step's mean acceleration; several draws per trajectory) and
runs the estimator's [p, v] filter (its stationary gain) for each assumed accelerometer
noise; prints the RMS errors of the estimated position and velocity against the truth,
beside the raw position's and a finite-difference velocity's.

Run: ``python studies/estimator_tuning.py RUN [--episodes 64 --level 6 --seed 1
--json OUT]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from marlmpc.envs import drone_world as dw
from marlmpc.envs.landing.estimator import EstimatorConfig, position_gain, transition
from marlmpc.envs.landing.transfer import TransferConfig
from marlmpc.eval.episodes import episode_runner, learned_controller
from marlmpc.eval.evaluate import episode_steps
from marlmpc.eval.outcomes import summary_for
from marlmpc.eval.runs import eval_env, load_run

ASSUMED_ACCEL_NOISE = (0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0)


def record(run_dir: str, episodes: int, level: int, seed: int):
    """(pos (T, W, 3), vel (T, W, 3), in_episode (T, W)) of the run's first episodes."""
    run = load_run(run_dir)
    env = eval_env(run.config, episodes, level)

    def trace(state):
        return jnp.stack([dw.position(state.sim)[:, 0], dw.velocity(state.sim)[:, 0]], axis=1)

    runner = episode_runner(
        env,
        learned_controller(env, run.learners),
        summary_for(run.config.env),
        episode_steps(env),
        trace=trace,
    )
    out = jax.device_get(runner(run.params, jax.random.key(seed), None))
    tr = np.asarray(out.trace, np.float64)
    return tr[:, :, 0], tr[:, :, 1], np.asarray(out.in_episode)


def filter_errors(pos, vel, live, cfg: EstimatorConfig, world: TransferConfig, draws: int, seed):
    """RMS (position, velocity) errors of the filter on measurements made from the truth."""
    rng = np.random.default_rng(seed)
    (F, G), K = transition(cfg.dt), position_gain(cfg)
    e_p, e_v = [], []
    for _ in range(draws):
        z = pos + world.position_noise * rng.standard_normal(pos.shape)
        acc = np.diff(vel, axis=0) / cfg.dt
        acc = acc + world.accel_noise * rng.standard_normal(acc.shape)
        s = np.zeros(pos.shape[1:] + (2,))
        s[..., 0] = z[0]
        for t in range(1, len(z)):
            pred = s @ F.T + acc[t - 1][..., None] * G
            s = pred + K * (z[t] - pred[..., 0])[..., None]
            m = live[t] & live[t - 1]
            e_p.append((s[..., 0] - pos[t])[m])
            e_v.append((s[..., 1] - vel[t])[m])
    rms = lambda e: float(np.sqrt(np.mean(np.square(np.concatenate(e)))))  # noqa: E731
    return rms(e_p), rms(e_v)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", help="a landing run directory or shipped policy")
    parser.add_argument("--episodes", type=int, default=64)
    parser.add_argument("--level", type=int, default=6)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--draws", type=int, default=4, help="noise draws per trajectory")
    parser.add_argument("--json", default=None, help="also write the results here")
    args = parser.parse_args()
    pos, vel, live = record(args.run, args.episodes, args.level, args.seed)
    world = TransferConfig()
    rows = []
    for a in ASSUMED_ACCEL_NOISE:
        cfg = EstimatorConfig(position_noise=world.position_noise, accel_noise=a)
        p, v = filter_errors(pos, vel, live, cfg, world, args.draws, args.seed)
        rows.append({"assumed_accel_noise": a, "position_rms": p, "velocity_rms": v})
        print(
            f"assumed accelerometer noise {a:5.3f} m/s^2: position {1e3 * p:.2f} mm,"
            f" velocity {v:.4f} m/s"
        )
    dt = EstimatorConfig().dt
    m = live[1:] & live[:-1]
    truth_diff = np.square((pos[1:] - pos[:-1]) / dt - vel[1:])[m]
    diff_err = float(np.sqrt(np.mean(truth_diff) + 2 * (world.position_noise / dt) ** 2))
    best = min(rows, key=lambda r: r["velocity_rms"])
    print(
        f"raw position {1e3 * world.position_noise:.2f} mm; finite-difference velocity"
        f" {diff_err:.4f} m/s; raw velocity noise of the world without the estimator"
        f" {world.velocity_noise} m/s; least velocity error assuming"
        f" {best['assumed_accel_noise']} m/s^2 (the world's: {world.accel_noise})"
    )
    if args.json:
        report = {
            "run": args.run,
            "episodes": args.episodes,
            "level": args.level,
            "seed": args.seed,
            "world": dataclasses.asdict(world),
            "rows": rows,
            "finite_difference_velocity_rms": diff_err,
            "best_assumed_accel_noise": best["assumed_accel_noise"],
        }
        Path(args.json).write_text(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
