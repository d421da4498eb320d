# MA-AC-MLP baseline, actor 512x512.
env: pursuit_evasion
actor:
  kind: mlp
  hidden: [512, 512]
ppo:
  lr_end: 1.0e-5
