# MA-AC-MPC drone and rover, each with its own actor (paper: N = 2, dt 0.02 s, 1.2e6 steps
# x 128 worlds); the curriculum advances at a 65 % landing rate per block of 640k
# world-steps and never goes back, as in the authors' runs.
# The update uses the MPC's first-order model from the rollout (ppo.mpc_update: linearized;
# learning as re-solving over 3 seeds on the quickstart settings, docs/results/training_cost.md).
env: landing
total_world_steps: 153600000
actor:
  kind: mpc
ppo:
  mpc_update: linearized
  lr_end: 1.0e-5
