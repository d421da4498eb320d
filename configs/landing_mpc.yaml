# MA-AC-MPC drone and rover, each with its own actor (paper: N = 2, dt 0.02 s, 1.2e6 steps
# x 128 worlds); the curriculum advances at a 65 % landing rate per block of 640k
# world-steps and never goes back, as in the authors' runs.
env: rover_landing
total_world_steps: 153600000
actor:
  kind: mpc
ppo:
  lr_end: 1.0e-5
