"""Gain tuning: evolution-strategies gradient estimates of a robustness objective fed to optax
(README.md in this folder). `tune(config, evaluate, out_dir)` with `evaluate` the lab seam."""

from .config import TuneConfig, load_config
from .tuner import TuneError, TuneResult, tune

__all__ = ["TuneConfig", "TuneError", "TuneResult", "load_config", "tune"]
