# MA-AC-MLP baseline for the landing task, actors 256x256 (paper: 1.2e6 steps x 128 worlds);
# the curriculum advances at a 65 % landing rate per block of 640k world-steps and never
# goes back, as in the authors' runs; the mean is bounded by tanh as their MLP policy.
env: landing
total_world_steps: 153600000
actor:
  kind: mlp
  mlp_mean: tanh
ppo:
  lr_end: 1.0e-5
