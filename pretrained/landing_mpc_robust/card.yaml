# What `marlmpc policies` and `marlmpc.list_policies()` show of this policy; the quoted rates
# are deterministic evaluations (marlmpc eval NAME --episodes 200 --level 6 --seed 1
# [--transfer]), checked by tests/test_pretrained.py.
task: landing
actors: MPC drone (delay compensation, thrust-gain estimate) + MPC rover, state estimator
level: 6
world_steps: 39.62M + 11.01M + 9.99M
quoted:
  landing_rate: 0.99
  landing_rate_transfer: 0.975
quoted_episodes: 200
quoted_seed: 1
card: docs/policies/landing_mpc_robust.md
