# MA-AC-MPC evaders vs. the pursuit law (paper: 2M vectorized steps x 128 worlds,
# lr 3e-4 decaying linearly to 1e-5, curriculum at a 70 % evader win rate).
env: pursuit_evasion
actor:
  kind: mpc
ppo:
  lr_end: 1.0e-5
