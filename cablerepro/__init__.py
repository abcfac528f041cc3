"""cablerepro: reproducible companion to Takahashi & Taniguchi, "Goal-Image Conditioned
Dynamic Cable Manipulation through Bayesian Inference and Multi-Objective Black-Box
Optimization"."""

__version__ = "0.1.0"
