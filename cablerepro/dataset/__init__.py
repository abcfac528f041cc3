"""Data collection and loading (paper section IV-B; book/specification.md, section Data collection and split).

The package: `files` (the format: constants, errors, shards, manifest, lock), `collection`
(the protocol, its chains and worker processes), `loading` (`load_dataset` and the pairs).

The paper records 12,001 frames at "1 Hz": after every fast move to a random target (each
joint uniform in [-90, 90] deg, re-drawn until the end-effector is inside the workspace) the
robot and the cable come to rest, and the binarised, dilated image and the measured joints
are stored.  Consecutive frames give the pairs (I_t, J_t, J_t+1, I_t+1) the forward model
learns from.

Here the frames come in `Scale.n_chains` independent chains of `Scale.frames_per_chain`
frames, each from its own seeded `reset`; simulated chains run in parallel processes.

Storage (a directory, standard formats only)::

    manifest.json                 configuration, seed, rig, simulator config, package
                                  versions, times, and every shard's SHA-256 and frame count
    chain000-shard0000.npz        frames 0..49 of chain 0 (`SHARD_FRAMES` per shard)
    chain000-shard0001.npz        ...

Each shard holds `images` (n, 42, 64) uint8 0/1, `joints` (n, 3) measured deg, `targets`
(n, 3) the commanded target that led to the frame (NaN where no move did: a chain's first
frame), `link` (n,) whether the frame follows the previous one by a move, `frame` (n,) the
index within the chain, the first `RGB_FRAMES` camera frames of the chain (for Fig. 1) and,
for rigs that support it, the rig's snapshot after the shard's last frame (`snap__*`).

Every file is written atomically (temporary file, fsync, `os.replace`) and the manifest is
updated after each shard, so an interrupted run (Ctrl-C, `kill -9`, power cut) keeps every
complete shard.  Running the same collection again continues from there: a simulated chain
restores the stored snapshot, and since every random draw depends only on (seed, chain,
frame) and on that snapshot, the finished dataset is bit-identical to an uninterrupted one.
(To make this hold by construction, an uninterrupted chain also restores its own snapshot
after every shard.)  The real rig has no snapshot; it resumes from its current physical state
with a fresh observation, and no pair spans the gap.
"""

from __future__ import annotations

from .collection import collect, reset_seed, target_rng
from .files import (
    COLLECTION_FIELDS,
    FORMAT,
    FORMAT_VERSION,
    IDENTITY_FIELDS,
    MANIFEST,
    RGB_FRAMES,
    SHARD_FRAMES,
    DatasetError,
    DatasetMismatchError,
    collection_config,
    read_shard,
    shard_name,
    write_manifest,
)
from .loading import Dataset, Pairs, load_dataset

__all__ = ["COLLECTION_FIELDS", "FORMAT", "FORMAT_VERSION", "IDENTITY_FIELDS", "MANIFEST",
           "RGB_FRAMES", "SHARD_FRAMES", "Dataset", "DatasetError", "DatasetMismatchError",
           "Pairs", "collect", "collection_config", "load_dataset", "read_shard", "reset_seed",
           "shard_name", "target_rng", "write_manifest"]
