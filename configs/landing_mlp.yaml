# MA-AC-MLP baseline for the landing task, actor 256x256.
env: rover_landing
total_world_steps: 153600000
curriculum_regress: 0.3
actor:
  kind: mlp
