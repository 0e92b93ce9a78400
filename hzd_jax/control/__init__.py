"""The walking controller in JAX (paper Sec. IV)."""
