# MA-AC-MPC evaders vs. the pursuit law, as the authors' published run: 2M vectorized steps
# x 128 worlds, lr 3e-4 decaying linearly to 1e-5, curriculum at a 70 % evader win rate per
# block of 640k world-steps. That run standardized no observations or states (its
# checkpoint holds only the value scaler).
# The update uses the MPC's first-order model from the rollout (ppo.mpc_update: linearized;
# learning as re-solving over 3 seeds, docs/results/training_cost.md).
env: pursuit_evasion
actor:
  kind: mpc
ppo:
  mpc_update: linearized
  lr_end: 1.0e-5
  normalize_inputs: false
