"""marlmpc.dynamics: continuous-time models (JAX) of the quadrotor and the X3 rover."""
