"""The robustness lab: batched MJX rollouts, sweeps, metrics, reports."""
