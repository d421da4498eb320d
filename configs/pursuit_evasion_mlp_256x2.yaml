# MA-AC-MLP baseline, actor 256x256 (paper, Table of network sizes).
env: pursuit_evasion
actor:
  kind: mlp
  hidden: [256, 256]
ppo:
  lr_end: 1.0e-5
