"""Deploying trained policies: ``export`` writes a self-contained artifact of a run's
deterministic policies (serialized ``jax.export`` programs and a JSON model card);
``runtime`` loads and runs one with JAX alone (no training code, no crazyflow).

``runtime`` imports nothing else of marlmpc, so a flight computer needs only ``jax``,
``numpy`` and this one module.

``loop`` flies an artifact in real time (``marlmpc fly``, ``flight.fly_policy``): a 50 Hz loop
between a plant's states and commands that logs its timing and the flight
(``flight_log``), on two backends: ``sim`` (crazyflow, through the policy's own env) and
``crazyflie`` (a Crazyflie through cflib, on motion-capture poses from ``mocap``).
"""
