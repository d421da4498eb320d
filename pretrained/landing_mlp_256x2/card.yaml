# What `marlmpc policies` and `marlmpc.list_policies()` show of this policy; the quoted rates
# are deterministic evaluations (marlmpc eval NAME --episodes 200 --level 6 --seed 1
# [--transfer]), checked by tests/test_pretrained.py.
task: landing
actors: MLP 256x2 drone + MLP 256x2 rover
level: 6
world_steps: 41.48M
quoted:
  landing_rate: 0.985
  landing_rate_transfer: 0.005
quoted_episodes: 200
quoted_seed: 1
card: docs/policies/landing_mlp_256x2.md
