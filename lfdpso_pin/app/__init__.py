"""The applications on top of the library: the ``lfdpso-pin`` command line, batch planning on Dask, the
settings both share, and the paper's experiment. Nothing here is imported by ``import lfdpso_pin``."""
