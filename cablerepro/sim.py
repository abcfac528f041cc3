"""The simulated rig: a planar 3-DoF arm dragging a 250 mm cable across a table, in pymunk
(paper section IV-A/B; book/specification.md, section The simulator).

Seen from above, so there is no in-plane gravity.  Units are millimetres, grams and seconds
(forces in g mm / s^2).  The cable is a chain of rigid segments joined by `PivotJoint`s; its
bending stiffness and damping are `DampedRotarySpring`s between neighbours.  Table friction is
pymunk's top-down idiom: per segment a `PivotJoint` (sliding) and a `GearJoint` (turning) to the
static body with `max_bias = 0` and `max_force` capped at the Coulomb limit, so a segment sticks
until the pull on it exceeds mu m g and then slides against a constant drag.  The first segment
is clamped to the end-effector (a pivot plus a bending spring to the last link).  The arm links
are kinematic bodies whose positions *and* velocities follow a smooth joint trajectory every
step, so the cable feels the arm's motion and keeps moving with inertia after the arm stops.
The links ride above the table and do not touch the cable; walls at three edges of the
785 x 515 mm workspace keep the cable in the camera's view (the base's edge is open).

Aleatory uncertainty (section I: "slight differences in friction conditions or delays in the
robot's motion") comes from explicit, seeded knobs in `SimConfig`; with all of them at zero the
simulator is deterministic and bit-reproducible across processes.  Each move builds a fresh
pymunk space from the state arrays, so continuing a run and restoring a snapshot (in this or
another process) take the identical path and give bit-identical results.
"""

from __future__ import annotations

import math

import numpy as np
import pymunk
import pymunk.batch

from . import imaging, kinematics
from .kinematics import LINK_LENGTHS_MM, WORKSPACE_MM
from .rig import Observation, SnapshotRig
from .simconfig import MoveInfo, SimConfig
from .simmotion import joint_trajectory, link_poses, render_rgb, servo_duration

SNAPSHOT_VERSION = 1




# ---------------------------------------------------------------------------------------------
# the rig


class SimRig(SnapshotRig):
    """The pymunk rig behind the `Rig` interface (book/specification.md, section The
    simulator).

    State: the cable's segment poses and velocities, the arm's joints, and the random stream,
    which is counter-based: the noise of move k is drawn from `default_rng([seed, k])`, so the
    stream's whole state is (seed, k) and travels in `snapshot()`.

    Targets are validated by `Rig.move` against the joint range only: the simulated table
    has an open base edge, and the planners clip their plans to the joint range, not to the
    workspace, so some of the commands the robot experiment executes put the end-effector
    beyond the workspace (the real rig refuses those).
    """

    check_workspace = False

    def __init__(self, config: SimConfig | None = None, seed: int | None = 0):
        self.config = config or SimConfig()
        self.last_move: MoveInfo | None = None
        self._obs: Observation | None = None
        self.reset(seed)

    # --- state ---------------------------------------------------------------------------

    def _lay_straight(self, joints_deg) -> None:
        """Cable straight out of the end-effector along the last link, at rest."""
        c = self.config
        n, L = c.n_segments, c.segment_mm
        ee = kinematics.end_effector(joints_deg)
        heading = np.pi / 2 + np.radians(np.sum(joints_deg))
        d = np.array([np.cos(heading), np.sin(heading)])
        self.seg_pos = ee + np.outer((np.arange(n) + 0.5) * L, d)
        self.seg_angle = np.full(n, heading)
        self.seg_vel = np.zeros((n, 2))
        self.seg_angvel = np.zeros(n)
        self.joints = np.asarray(joints_deg, np.float64).copy()

    def reset(self, seed: int | None = None) -> Observation:
        """A seeded random rest pose: the cable laid straight out of the arm at 0 deg, then
        `reset_moves` fast moves to random targets (section IV-B's sampling)."""
        if seed is None:
            seed = int(np.random.SeedSequence().entropy % (1 << 63))
        if not 0 <= int(seed) < (1 << 63):
            raise ValueError(f"seed must be in [0, 2**63), got {seed}")
        self.seed = int(seed)
        self.n_moves = 0
        self._lay_straight(np.zeros(3))
        layout = np.random.default_rng([self.seed, (1 << 63) - 1])
        for _ in range(self.config.reset_moves):
            self._step_to(kinematics.random_target(layout), None)
        self._obs = None
        return self.observe()

    def cable_points(self) -> np.ndarray:
        """The cable as a polyline (n_segments + 1, 2) in mm: its end at the end-effector, then
        the far end of every segment."""
        L = self.config.segment_mm
        d = np.stack([np.cos(self.seg_angle), np.sin(self.seg_angle)], axis=-1) * (L / 2)
        return np.concatenate([self.seg_pos[:1] - d[:1], self.seg_pos + d], axis=0)

    def cable_length(self) -> float:
        """Length of the polyline through the chain's joints (the midpoints of neighbouring
        segment ends), in mm; 250 mm when no joint has opened."""
        L = self.config.segment_mm
        d = np.stack([np.cos(self.seg_angle), np.sin(self.seg_angle)], axis=-1) * (L / 2)
        heads, tails = self.seg_pos - d, self.seg_pos + d
        knots = np.concatenate([heads[:1], (tails[:-1] + heads[1:]) / 2, tails[-1:]], axis=0)
        return float(np.sum(np.linalg.norm(np.diff(knots, axis=0), axis=-1)))

    def observe(self) -> Observation:
        """The current frame (rendered), its model-grid image and the joints; nothing moves."""
        if self._obs is None:
            points = self.cable_points()
            rgb = render_rgb(self.joints, points)
            self._obs = Observation(rgb=rgb, image=imaging.rgb_to_grid(rgb),
                                    joints=self.joints.copy(), state=points.astype(np.float32))
        return self._obs

    def snapshot(self) -> dict[str, np.ndarray]:
        """The whole state as a dict of numpy arrays (storable with `np.savez`)."""
        return {
            "version": np.array(SNAPSHOT_VERSION, np.int64),
            "seg_pos": self.seg_pos.copy(),
            "seg_angle": self.seg_angle.copy(),
            "seg_vel": self.seg_vel.copy(),
            "seg_angvel": self.seg_angvel.copy(),
            "joints": self.joints.copy(),
            "stream": np.array([self.seed, self.n_moves], np.int64),
        }

    def restore(self, snap, *, stream: bool = True) -> None:
        """Return exactly to a state from `snapshot()` (also one loaded from an .npz file).

        With `stream=False` only the physical state is restored and the rig's random stream
        runs on, so repeating a command draws fresh noise, as on the real rig."""
        try:
            version = int(np.asarray(snap["version"]))
            arrays = {k: np.array(snap[k], np.float64)
                      for k in ("seg_pos", "seg_angle", "seg_vel", "seg_angvel", "joints")}
            seed, n_moves = (int(v) for v in np.asarray(snap["stream"], np.int64))
        except (KeyError, TypeError, ValueError) as e:
            raise ValueError(f"not a SimRig snapshot: {e}") from e
        n = self.config.n_segments
        if version != SNAPSHOT_VERSION:
            raise ValueError(f"snapshot version {version}, this simulator reads {SNAPSHOT_VERSION}")
        if (arrays["seg_pos"].shape != (n, 2) or arrays["seg_vel"].shape != (n, 2)
                or arrays["seg_angle"].shape != (n,) or arrays["seg_angvel"].shape != (n,)
                or arrays["joints"].shape != (3,)):
            raise ValueError(f"snapshot does not match a cable of {n} segments and a 3-joint arm")
        for k, v in arrays.items():
            setattr(self, k, v)
        if stream:
            self.seed, self.n_moves = seed, n_moves
        self._obs = None
        self.last_move = None

    def close(self) -> None:
        """Nothing to release in simulation."""

    # --- motion ----------------------------------------------------------------------------

    def _move(self, target_deg: np.ndarray, duration_s: float | None = None) -> Observation:
        """The hook of `Rig.move`, which has validated `target_deg` (shape (3,), finite, within
        [-90, 90] deg; the simulator does not check the workspace: the open base edge lets the
        end-effector pass beyond it).  Moves the arm along a fast smooth trajectory (the
        config's `move_duration_s`, or `duration_s`, e.g. 5 s for a slow move), simulates
        until the cable is at rest (or `settle_cap_s` has passed) and observes (section
        IV-B).  `last_move` tells how long it took to settle."""
        if duration_s is not None:
            duration_s = float(duration_s)
            if not (math.isfinite(duration_s) and duration_s > 0):
                raise ValueError(f"duration_s must be positive and finite, got {duration_s}")
        self._step_to(target_deg, duration_s)
        self._obs = None
        return self.observe()

    def _draw_noise(self, rng: np.random.Generator) -> dict:
        """This move's noise.  Every draw is made whatever the knobs, so a knob at zero changes
        nothing else; a knob at zero contributes exactly nothing."""
        c = self.config
        z_fric = rng.standard_normal()
        z_seg = rng.standard_normal(c.n_segments)
        z_stiff = rng.standard_normal()
        u_delay = rng.random(3)
        z_dur = rng.standard_normal(3)
        z_track = rng.standard_normal(3)
        z_final = rng.standard_normal(3)
        fric = max(0.2, 1.0 + c.friction_jitter * z_fric)
        return {
            "friction": fric * np.maximum(0.2, 1.0 + c.friction_jitter_segment * z_seg),
            "stiffness": max(0.2, 1.0 + c.stiffness_jitter * z_stiff),
            "delay": c.start_delay_s * u_delay,
            "duration": np.maximum(0.25, 1.0 + c.duration_jitter * z_dur),
            "wobble": c.track_noise_deg * z_track,
            "final": c.final_error_deg * z_final,
        }

    def _build_space(self, noise: dict):
        """A fresh space holding the current state (so every move starts from the arrays)."""
        c = self.config
        n, L = c.n_segments, c.segment_mm
        space = pymunk.Space()
        space.iterations = c.iterations
        space.collision_slop = c.collision_slop_mm
        static = space.static_body
        w, h = WORKSPACE_MM
        # Walls on the left, far and right edges keep the cable in view.  The base's edge
        # (y = 0) is open: the end-effector can pass beyond it (targets are only checked
        # against the joint range), and a wall there would pinch the clamped cable.
        wall_r = 10.0
        corners = [(-wall_r, -h), (-wall_r, h + wall_r), (w + wall_r, h + wall_r),
                   (w + wall_r, -h)]
        for a, b in zip(corners, corners[1:], strict=False):
            wall = pymunk.Segment(static, a, b, wall_r)
            wall.friction = c.wall_friction
            space.add(wall)

        pos, ang = link_poses(self.joints[None])
        links = []
        for i in range(3):
            body = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
            body.position = tuple(pos[0, i])
            body.angle = float(ang[0, i])
            links.append(body)
        space.add(*links)

        m = c.cable_mass_g / n
        moment = pymunk.moment_for_segment(m, (-L / 2, 0), (L / 2, 0), c.cable_radius_mm)
        mu_g = c.friction_mu * c.gravity_mm_s2 * m
        k_bend = c.bend_stiffness * noise["stiffness"]
        no_self = pymunk.ShapeFilter(group=1)
        segs = []
        for i in range(n):
            body = pymunk.Body(m, moment)
            body.position = tuple(self.seg_pos[i])
            body.angle = float(self.seg_angle[i])
            body.velocity = tuple(self.seg_vel[i])
            body.angular_velocity = float(self.seg_angvel[i])
            shape = pymunk.Segment(body, (-L / 2, 0), (L / 2, 0), c.cable_radius_mm)
            shape.friction = c.wall_friction
            shape.filter = no_self
            space.add(body, shape)
            segs.append(body)
        # Constraints are solved in the order they are added: friction first, then the chain
        # from the end-effector outwards, so that each solver pass carries the arm's pull down
        # the whole cable and the joints of the chain have the last word.
        for i, body in enumerate(segs):
            slide = pymunk.PivotJoint(static, body, (0, 0), (0, 0))
            slide.max_bias = 0.0
            slide.max_force = mu_g * noise["friction"][i]
            turn = pymunk.GearJoint(static, body, 0.0, 1.0)
            turn.max_bias = 0.0
            turn.max_force = mu_g * noise["friction"][i] * L / 4  # uniform pressure on a rod
            space.add(slide, turn)
        chain = [pymunk.PivotJoint(links[2], segs[0], (LINK_LENGTHS_MM[2], 0), (-L / 2, 0))]
        chain += [pymunk.PivotJoint(a, b, (L / 2, 0), (-L / 2, 0))
                  for a, b in zip(segs, segs[1:], strict=False)]
        springs = [pymunk.DampedRotarySpring(links[2], segs[0], 0.0, c.clamp_stiffness,
                                             c.bend_damping)]
        springs += [pymunk.DampedRotarySpring(a, b, 0.0, k_bend, c.bend_damping)
                    for a, b in zip(segs, segs[1:], strict=False)]
        for joint in chain:
            joint.error_bias = c.joint_error_bias
        space.add(*springs, *chain)
        return space, links, segs

    def _step_to(self, target: np.ndarray, duration_s: float | None) -> None:
        """Simulate the move to a validated target; updates the state and `last_move`."""
        c = self.config
        rng = np.random.default_rng([self.seed, self.n_moves])
        self.n_moves += 1
        noise = self._draw_noise(rng)
        reached = np.clip(target + noise["final"], -kinematics.JOINT_LIMIT_DEG,
                          kinematics.JOINT_LIMIT_DEG)
        # One duration for all joints, long enough that the joint moving furthest stays within
        # the servo's speed; its jitter never takes a joint past that speed either.
        fastest = servo_duration(self.joints, reached, c.max_joint_speed_deg_s)
        base = max(duration_s or c.move_duration_s, float(np.max(fastest)))
        dur = np.maximum(base * noise["duration"], fastest)
        # A move whose chain's length changes by more than `refine_stretch`, or whose cable is
        # still moving at the cap, is simulated again from the same state with steps half as
        # long, up to `refine_levels` times.  The choice depends only on the state and the
        # noise, so the simulator stays deterministic.
        for level in range(c.refine_levels + 1):
            last = level == c.refine_levels
            result = self._simulate(noise, reached, dur, c.dt_s / 2**level,
                                    c.settle_dt_s / 2**level, None if last else c.refine_stretch)
            if result is not None:
                break
        state, traj_end, info = result
        self.seg_pos, self.seg_angle = state[:, 0:2].copy(), state[:, 2].copy()
        self.seg_vel, self.seg_angvel = state[:, 3:5].copy(), state[:, 5].copy()
        self.joints = traj_end.copy()
        self.last_move = MoveInfo(**info, commanded=target.copy(), reached=self.joints.copy(),
                                  refined=level)

    def _simulate(self, noise: dict, reached: np.ndarray, dur: np.ndarray, dt: float,
                  sdt: float, give_up: float | None):
        """One attempt at the move from the current state, which it leaves untouched.  Returns
        None as soon as the measured stretch exceeds `give_up`, or when the cable is still moving
        at the cap (only when `give_up` is given)."""
        c = self.config
        traj = joint_trajectory(self.joints, reached, dt, dur, noise["delay"], noise["wobble"])
        lpos, lang = link_poses(traj)
        # Velocities that carry each link exactly from one pose of the trajectory to the next.
        lvel = (np.diff(lpos, axis=0) / dt).tolist()
        lw = (np.diff(lang, axis=0) / dt).tolist()

        space, links, segs = self._build_space(noise)
        probe = _Probe(space, segs, c.segment_mm)
        step = space.step
        max_gap = max_stretch = 0.0
        limit = math.inf if give_up is None else give_up
        n_motion = len(traj) - 1
        # Only the last link carries the cable, so only it is driven step by step (through the
        # property setters, which skip pymunk's per-attribute check); the other links touch
        # nothing and are placed at the end.
        ee_link = links[2]
        set_v, set_w = pymunk.Body.velocity.fset, pymunk.Body.angular_velocity.fset
        lvel3 = [v[2] for v in lvel]
        lw3 = [w[2] for w in lw]
        check = c.stretch_check_steps
        for k in range(n_motion):
            set_v(ee_link, lvel3[k])
            set_w(ee_link, lw3[k])
            step(dt)
            if k % check == 0:
                gap, stretch = probe.gaps()
                max_gap, max_stretch = max(max_gap, gap), max(max_stretch, stretch)
                if max_stretch > limit:
                    return None
        # the arm holds still at the last pose of its trajectory
        for body, p, a in zip(links, lpos[-1].tolist(), lang[-1].tolist(), strict=True):
            body.position = p
            body.angle = a
            body.velocity = (0.0, 0.0)
            body.angular_velocity = 0.0
        cap = int(math.ceil(c.settle_cap_s / sdt - 1e-9))
        n_settle = 0
        capped = True
        while n_settle < cap:
            for _ in range(c.settle_check_steps):
                step(sdt)
            n_settle += c.settle_check_steps
            if probe.fastest() < c.settle_speed_mm_s:
                capped = False
                break
        gap, stretch = probe.gaps()
        max_gap, max_stretch = max(max_gap, gap), max(max_stretch, stretch)
        if max_stretch > limit or (capped and give_up is not None):
            return None
        info = dict(motion_s=n_motion * dt, settle_s=n_settle * sdt, capped=capped,
                    steps=n_motion + n_settle, max_gap_mm=max_gap, max_stretch=max_stretch)
        return probe.read(), traj[-1], info


_FIELDS = (pymunk.batch.BodyFields.POSITION | pymunk.batch.BodyFields.ANGLE
           | pymunk.batch.BodyFields.VELOCITY | pymunk.batch.BodyFields.ANGULAR_VELOCITY)
_LAYOUT = pymunk.batch.get_body_layout(_FIELDS)
_COLUMNS = [_LAYOUT[f][0] + i for f, n in ((pymunk.batch.BodyFields.POSITION, 2),
                                           (pymunk.batch.BodyFields.ANGLE, 1),
                                           (pymunk.batch.BodyFields.VELOCITY, 2),
                                           (pymunk.batch.BodyFields.ANGULAR_VELOCITY, 1))
            for i in range(n)]


class _Probe:
    """Reads the cable's state from the space in one call (pymunk.batch): columns x, y, angle,
    vx, vy, w per segment."""

    def __init__(self, space: pymunk.Space, segs: list[pymunk.Body], segment_mm: float):
        self.space = space
        self.buf = pymunk.batch.Buffer()
        pymunk.batch.get_space_bodies(space, pymunk.batch.BodyFields.BODY_ID, self.buf)
        ids = list(memoryview(self.buf.int_buf()).cast("P"))
        self.rows = np.array([ids.index(b.id) for b in segs])
        self.half = segment_mm / 2
        self.length = segment_mm * len(segs)

    def read(self) -> np.ndarray:
        self.buf.clear()
        pymunk.batch.get_space_bodies(self.space, _FIELDS, self.buf)
        data = np.frombuffer(self.buf.float_buf(), np.float64).reshape(-1, _LAYOUT.float_stride)
        return data[self.rows][:, _COLUMNS]

    def fastest(self) -> float:
        """The largest speed of any segment's end, mm/s."""
        s = self.read()
        return float(np.sqrt(np.max(np.sum(s[:, 3:5] ** 2, axis=1))) + np.max(np.abs(s[:, 5]))
                     * self.half)

    def gaps(self) -> tuple[float, float]:
        """The widest opening of a joint of the chain (mm) and the relative change of the
        length of the polyline through the joints, stretched or squeezed."""
        s = self.read()
        d = np.stack([np.cos(s[:, 2]), np.sin(s[:, 2])], axis=-1) * self.half
        heads, tails = s[:, 0:2] - d, s[:, 0:2] + d
        gap = tails[:-1] - heads[1:]
        knots = np.concatenate([heads[:1], (tails[:-1] + heads[1:]) / 2, tails[-1:]], axis=0)
        links = np.diff(knots, axis=0)
        length = np.sum(np.hypot(links[:, 0], links[:, 1]))
        return float(np.sqrt(np.max(np.sum(gap**2, axis=1)))), float(abs(length / self.length - 1.0))
