"""Where the project keeps what it reads and writes.

- `RESULTS` (data/results/): the committed full-scale results the book reads, with a manifest.
- `CACHE` (data/cache/, git-ignored; `CABLEREPRO_CACHE` overrides it): everything computed
  on demand, keyed by the configuration that made it.
"""

from __future__ import annotations

import os
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "data"
RESULTS = DATA / "results"


def cache_dir() -> Path:
    """The cache folder (created on first use); read at call time so tests and CI can point
    `CABLEREPRO_CACHE` at an empty folder."""
    path = Path(os.environ.get("CABLEREPRO_CACHE", DATA / "cache"))
    path.mkdir(parents=True, exist_ok=True)
    return path
