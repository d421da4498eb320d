# MA-AC-MPC on the landing task with a hand-set initial drone controller (not the paper's
# settings: it gives N = 2, dt 0.02 s and no initial policy). The quickstart trains this
# preset at small sizes. The untrained drone MPC actor: dt 0.1 s (at 0.02 s the 0.04 s
# horizon hardly sees positions), position references absolute within 0.5 m of the pad
# centre, every weight at 10^0 except the horizontal position (10^2.1) and horizontal
# velocity (10^0.9) weights, the height reference 0.1 m below the pad surface. Measured on
# level 1 (64 episodes, untrained): 100 % landed with deterministic actions, 100 / 86 / 27 %
# with noise std 0.05 / 0.08 / 0.135 on every normalized action (yaw noise sinks the drone:
# 81 % at std 0.135 with yaw std 0.02). Weaker priors failed: horizontal position weight
# 10^0.6 and velocity 10^0 landed 98 % deterministically but 2 % at std 0.05 (it touched
# down beside the pad's 0.07 m landing zone), and PPO turned it into hovering (0 %).
# The rover takes the same position_xy prior (references at the drone's position).
env: rover_landing
total_world_steps: 153600000
curriculum_regress: 0.3
actor:
  kind: mpc
  log_std_init: -2.0
  mpc_dt: 0.1
  mpc_position_reference: absolute
  position_offset: 0.5
  weight_log10_range: [-3.0, 3.0]
  mpc_velocity_prior: null
  mpc_weight_prior: {position_xy: 0.85, velocity_xy: 0.65}
  mpc_reference_prior: {position_z: 0.4}
