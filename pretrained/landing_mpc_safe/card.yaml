# What `marlmpc policies` and `marlmpc.list_policies()` show of this policy; the quoted rates
# are deterministic evaluations (marlmpc eval NAME --episodes 200 --level 6 --seed 1
# [--transfer]), checked by tests/test_pretrained.py.
task: landing
actors: constrained MPC drone (sink rate, tilt, funnel) with thrust adaptation + MPC
  rover, state estimator
level: 6
world_steps: 39.62M + 11.01M
quoted:
  landing_rate: 0.995
  landing_rate_transfer: 0.98
quoted_episodes: 200
quoted_seed: 1
card: docs/policies/landing_mpc_safe.md
