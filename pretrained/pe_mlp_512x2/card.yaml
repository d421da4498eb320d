# What `marlmpc policies` and `marlmpc.list_policies()` show of this policy; the quoted rates
# are deterministic evaluations (marlmpc eval NAME --episodes 500 --level 10 --seed 1
# [--transfer]), checked by tests/test_pretrained.py.
task: pursuit_evasion
actors: MLP 512x2 evaders (shared policy), published settings
level: 10
world_steps: 100.01M
quoted:
  evader_win_rate: 1.0
quoted_episodes: 500
quoted_seed: 1
card: docs/policies/pe_mlp_512x2.md
