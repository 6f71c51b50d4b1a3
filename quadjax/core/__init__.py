"""The simulator proper: the blocks of the paper's Fig. 3, the loop, integrators and metrics (pure JAX)."""
