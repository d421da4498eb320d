"""Deploying trained policies: ``export`` writes a self-contained artifact of a run's
deterministic policies (serialized ``jax.export`` programs and a JSON model card);
``runtime`` loads and runs one with JAX alone (no training code, no crazyflow).

``runtime`` imports nothing else of marlmpc, so a flight computer needs only ``jax``,
``numpy`` and this one module.
"""
