"""Studies over many runs: sampling of variants, Monte-Carlo robustness, gain tuning."""

from .montecarlo import MonteCarloResult, montecarlo
from .sampling import Distribution, JointNormal, parse_vary
from .tune import TuneResult, tune

__all__ = ["Distribution", "JointNormal", "MonteCarloResult",
           "TuneResult", "montecarlo", "parse_vary", "tune"]
