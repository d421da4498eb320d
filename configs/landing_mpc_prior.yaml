# MA-AC-MPC on the landing task with a hand-set initial drone controller (not the paper's
# settings: it gives N = 2, dt 0.02 s and no initial policy). The quickstart trains this
# preset at small sizes. The untrained MPC actors (actor.mpc_cost, every initial value in
# physical units): dt 0.1 s (at 0.02 s the 0.04 s horizon hardly sees positions); weight
# exponents over [-3, 3]; drone position references absolute within 0.5 m of the pad
# centre, horizontal position weight 10^2.1, horizontal velocity weight 10^0.9, every other
# weight 10^0, height reference 0.1 m below the pad surface; the rover's position
# reference absolute within 0.5 m of the drone's (x, y), weight 10^2.1.
# The update uses the MPC's first-order model from the rollout (ppo.mpc_update: linearized;
# learning as re-solving over 3 seeds at the quickstart's sizes, docs/results/training_cost.md).
env: landing
total_world_steps: 153600000
actor:
  kind: mpc
  log_std_init: -2.0
  mpc_dt: 0.1
  mpc_cost:
    position_xy:
      reference: absolute
      reference_low: [-0.5]
      reference_high: [0.5]
      weight_log10: [-3.0, 3.0]
      weight_init: [2.1]
    position_z:
      reference: absolute
      reference_low: [-0.5]
      reference_high: [0.5]
      weight_log10: [-3.0, 3.0]
      reference_init: [-0.1]
    attitude: {weight_log10: [-3.0, 3.0]}
    velocity_xy: {weight_log10: [-3.0, 3.0], weight_init: [0.9]}
    velocity_z: {weight_log10: [-3.0, 3.0]}
    body_rates: {weight_log10: [-3.0, 3.0]}
    controls: {weight_log10: [-3.0, 3.0]}
    heading: {weight_log10: [-3.0, 3.0]}
    velocity: {weight_log10: [-3.0, 3.0]}
ppo:
  mpc_update: linearized
  lr_end: 1.0e-5
