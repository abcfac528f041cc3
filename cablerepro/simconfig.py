"""The simulator's parameters: `SimConfig`, its noise levels and what one move reports
(book/specification.md, sections The simulator and Noise knobs).  Kept apart from the
physics in `cablerepro.sim` so that keys, sweeps and tests can name a configuration without
importing pymunk."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import ClassVar

import numpy as np


@dataclass(frozen=True)
class SimConfig:
    """Parameters of the simulated rig (book/specification.md, sections The simulator
    and Noise knobs).  Units: mm, g, s.

    The physical defaults describe a light, flexible 250 mm cable (1 g per 10 mm; bending
    stiffness EI = k L = 2e-5 N m^2, a thin signal cable) on a table with a friction
    coefficient of 0.4, so it stops within a few tenths of a second after the arm does, as a
    real cable on a table does.  The arm moves in 0.4 s (section IV-B: "the robot moves
    quickly"), or longer where a joint would otherwise exceed the XM430-W350's no-load speed
    (46 rpm = 276 deg/s at 12 V; a minimum-jerk profile peaks at 1.875 times its mean speed),
    so a 180 deg swing takes about 1.2 s; the cable whips.  The motion is integrated at 0.6 ms
    steps, the slide to rest at 2 ms, and the chain's joints are pulled shut almost at once
    (`joint_error_bias`); a move whose cable length changes by more than 0.6 % at a check, or
    that does not come to rest before the cap, is simulated again from the same state with
    half the steps (at most twice).  Over 300 random moves, checked at every step, the length
    stays within 0.6 % at all times (median 0.04 %) at the default and high noise levels.

    The noise knobs (aleatory uncertainty, paper section I: friction conditions and delays of
    the robot's motion) default to a level at which a repeated command gives a visibly
    different image; `sim_config("zero")` switches them all off and makes the simulator
    deterministic.
    """

    # --- cable ---
    cable_length_mm: float = 250.0
    n_segments: int = 25  # rigid segments of the chain (>= 25)
    cable_mass_g: float = 25.0
    cable_radius_mm: float = 2.5  # collision radius against the walls (drawn `CABLE_DRAWN_MM` wide)
    bend_stiffness: float = 2.0e6  # g mm^2 / s^2 per rad, per joint between segments
    bend_damping: float = 1.0e4  # g mm^2 / s per rad, per joint
    clamp_stiffness: float = 2.0e6  # bending spring between the last link and the cable
    friction_mu: float = 0.4  # Coulomb coefficient of cable on table
    gravity_mm_s2: float = 9810.0  # only sets the normal force of the table friction
    wall_friction: float = 0.3
    # --- integration ---
    dt_s: float = 0.0006  # step while the arm moves and the cable whips
    settle_dt_s: float = 0.002  # step while the cable slides to rest
    iterations: int = 4  # pymunk solver iterations per step
    joint_error_bias: float = 1e-48  # share of a chain joint's opening left after 1 s
    refine_stretch: float = 0.006  # simulate a move again with half the steps above this
    refine_levels: int = 2  # at most this many halvings
    collision_slop_mm: float = 0.05  # allowed overlap, well below one camera pixel (1.23 mm)
    # --- motion ---
    move_duration_s: float = 0.4  # minimum-jerk joint trajectory, "the robot moves quickly"
    max_joint_speed_deg_s: float = 276.0  # XM430-W350 no-load speed, 46 rpm at 12 V
    settle_speed_mm_s: float = 2.0  # at rest when no point of the cable moves faster than this
    settle_check_steps: int = 10  # check for rest every this many steps
    stretch_check_steps: int = 10  # measure the chain's stretch every this many motion steps
    settle_cap_s: float = 3.0  # give up waiting for rest after this long past the motion
    reset_moves: int = 2  # random moves from a straight lay that make a reset's rest pose
    # --- aleatory uncertainty: each knob is drawn afresh for every move; 0 switches it off ---
    friction_jitter: float = 0.10  # relative std of the table friction, whole cable
    friction_jitter_segment: float = 0.05  # relative std of the friction, per segment
    stiffness_jitter: float = 0.05  # relative std of the bending stiffness, whole cable
    start_delay_s: float = 0.02  # each joint starts after a delay uniform in [0, this]
    duration_jitter: float = 0.03  # relative std of each joint's motion duration
    track_noise_deg: float = 0.5  # std of a smooth servo deviation along the trajectory
    final_error_deg: float = 0.2  # std of the joint error where the servo comes to rest

    NOISE_FIELDS: ClassVar[tuple[str, ...]] = (
        "friction_jitter", "friction_jitter_segment", "stiffness_jitter", "start_delay_s",
        "duration_jitter", "track_noise_deg", "final_error_deg")

    def __post_init__(self):
        if self.n_segments < 2:
            raise ValueError("the cable needs at least 2 segments")
        if (min(self.dt_s, self.settle_dt_s, self.move_duration_s, self.max_joint_speed_deg_s)
                <= 0 or self.settle_cap_s < 0):
            raise ValueError("dt_s, settle_dt_s, move_duration_s and max_joint_speed_deg_s must "
                             "be positive, settle_cap_s >= 0")
        for name in self.NOISE_FIELDS:
            if getattr(self, name) < 0:
                raise ValueError(f"noise knob {name} must be >= 0")

    @property
    def segment_mm(self) -> float:
        return self.cable_length_mm / self.n_segments

    def replace(self, **changes) -> SimConfig:
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def noise_free(self) -> SimConfig:
        return self.replace(**{k: 0.0 for k in self.NOISE_FIELDS})


NOISE_LEVELS = ("zero", "default", "high")


def sim_config(noise: str = "default", **changes) -> SimConfig:
    """The simulator's configuration at an uncertainty level (config.Scale.sim_noise):
    "zero" (deterministic), "default" (the documented defaults of `SimConfig`) or "high"
    (every knob 2.5 times the default)."""
    base = SimConfig()
    if noise == "zero":
        base = base.noise_free()
    elif noise == "high":
        base = base.replace(**{k: 2.5 * getattr(base, k) for k in SimConfig.NOISE_FIELDS})
    elif noise != "default":
        raise ValueError(f"unknown noise level {noise!r}; choose one of {list(NOISE_LEVELS)}")
    return base.replace(**changes)


@dataclass(frozen=True)
class MoveInfo:
    """What happened during the last move."""

    motion_s: float  # duration of the arm's trajectory, delays included
    settle_s: float  # time from the end of the trajectory until the cable was at rest
    capped: bool  # True when the cable was still moving at `settle_cap_s`
    steps: int  # physics steps in all
    max_gap_mm: float  # largest opening of a joint of the chain during the move
    max_stretch: float  # largest relative change of the cable's length during the move
    commanded: np.ndarray  # the target as commanded, deg
    reached: np.ndarray  # where the servos came to rest, deg
    refined: int = 0  # how often the step was halved to hold the chain together
