# MA-AC-MLP baseline, actor 512x2 (paper, Table of network sizes); as the authors' MLP runs,
# observations and states are standardized by running statistics.
env: pursuit_evasion
actor:
  kind: mlp
  hidden: [512, 512]
ppo:
  lr_end: 1.0e-5
  normalize_inputs: true
