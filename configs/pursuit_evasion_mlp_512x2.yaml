# MA-AC-MLP baseline, actor 512x2 / critic 512x2 (paper, Table 4); as the authors' MLP runs,
# the mean is bounded by tanh and observations and states are standardized by running
# statistics.
env: pursuit_evasion
actor:
  kind: mlp
  mlp_mean: tanh
  hidden: [512, 512]
critic:
  hidden: [512, 512]
ppo:
  lr_end: 1.0e-5
  normalize_inputs: true
