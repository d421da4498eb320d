"""A drone landing on a moving mecanum rover (the paper's heterogeneous task): settings and
curriculum (``config``), observations (``observations``), events (``events``), rewards
(``rewards``), a scripted controller (``scripted``) and the environment (``env``)."""
