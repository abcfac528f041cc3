"""The forward models f_theta(I_t, J_t, J_t+1) -> I_t+1 (paper section II-A, Fig. 2, eq. 1),
one module per architecture, each registered once (`registry`):

- `paper`: the paper's CNN encoder, fully connected join and patch decoder;
- `kin`: I_t's features once per plan and a FiLM head per candidate on the arm's drawn
  kinematics;
- `unet`: a FiLM U-Net over I_t and the drawn arm, all of it per candidate;
- `frame`: I_t's features sampled per candidate in a window that turns with the
  end-effector at J_t+1;
- `state`: the cable as a chain of points, estimated from I_t, moved by an MLP of the
  command and drawn on the grid.

They share one interface (`base.ForwardModelBase`: ``encode`` once per plan, ``decode`` of
many candidates against that code, the checks of `checks`); `drawing` draws the arm on the
grid for the last three; `averages` makes models of models (mirror averaging, ensembles);
`checkpoint` saves and loads them; `profile` measures them (layer table, decode time, block
artefacts).  A planner that decodes in a loop should call `keep_freed_memory()` once.
"""

from . import frame, kin, paper, state, unet  # noqa: F401 - each registers its architecture
from .averages import (
    MIRROR_AVERAGES,
    Ensemble,
    MirrorAveraged,
    check_mirror_average,
    check_points_for,
    for_planning,
    is_forward_model,
    mirror_label,
)
from .base import DECODE_CHUNK, ForwardModelBase
from .checkpoint import (
    CHECKPOINT_FORMAT,
    CheckpointError,
    CheckpointNotFoundError,
    load_checkpoint,
    save_checkpoint,
)
from .checks import ModelInputError
from .frame import FrameConfig, FrameForwardModel
from .kin import KinConfig, KinematicForwardModel
from .paper import ForwardModel, ModelConfig
from .profile import (
    block_artefact_ratio,
    count_parameters,
    decode_repeats,
    keep_freed_memory,
    layer_summary,
    layer_table,
    model_device,
    time_decoder,
)
from .registry import (
    ARCHITECTURES,
    Architecture,
    Recipe,
    build_model,
    get,
    key_values,
    recipe,
    scale_key,
    train_batch,
    unused_fields,
)
from .state import StateConfig, StateForwardModel
from .unet import UNetConfig, UNetForwardModel

__all__ = [
    "ARCHITECTURES", "Architecture", "MIRROR_AVERAGES", "CHECKPOINT_FORMAT", "CheckpointError",
    "CheckpointNotFoundError", "DECODE_CHUNK", "Ensemble", "ForwardModel", "ForwardModelBase",
    "FrameConfig", "FrameForwardModel", "KinConfig", "KinematicForwardModel", "MirrorAveraged",
    "ModelConfig", "ModelInputError", "Recipe", "StateConfig", "StateForwardModel", "UNetConfig",
    "UNetForwardModel",
    "block_artefact_ratio", "build_model", "check_mirror_average", "check_points_for",
    "count_parameters",
    "decode_repeats", "for_planning", "get", "is_forward_model", "keep_freed_memory",
    "key_values", "layer_summary", "layer_table", "load_checkpoint", "mirror_label",
    "model_device", "recipe", "save_checkpoint", "scale_key", "time_decoder", "train_batch",
    "unused_fields",
]
