"""cablerepro: reproducible companion to Takahashi & Taniguchi, "Goal-Image Conditioned
Dynamic Cable Manipulation through Bayesian Inference and Multi-Objective Black-Box
Optimization"."""

__version__ = "0.1.0"

import warnings as _warnings

# tqdm.auto (imported by Optuna and others) warns when a notebook has no ipywidgets front end;
# the book's pages use plain text progress, so the warning would only be printed into a page.
_warnings.filterwarnings("ignore", message="IProgress not found")
