"""Gait library: Bézier curves, gait records and library files (the offline/online contract), the JAX GaitLibrary."""
