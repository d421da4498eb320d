# MA-AC-MPC drone and rover, each with its own actor (paper: 1.2e6 steps x 128 worlds);
# the curriculum advances at a 65 % landing rate and goes back at 30 %.
env: rover_landing
total_world_steps: 153600000
curriculum_regress: 0.3
actor:
  kind: mpc
