"""Two learning evaders against two guided pursuers (the paper's first benchmark):
settings and curriculum (``config``), death rules and rewards (``rules``), the pursuers'
guidance law (``pursuer_law``) and the environment (``env``)."""
