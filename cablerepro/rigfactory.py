"""`make_rig(spec, **options)`: every rig of the project from one spec string.

    "sim:<level>"         the pymunk simulator (`cablerepro.sim.SimRig`) at an uncertainty
                          level of `simconfig.NOISE_LEVELS`: "sim:zero", "sim:default", "sim:high";
                          options: `seed` (default 0) and any `SimConfig` field to change
    "real:<rig.json>"     the Dynamixel arm and the RealSense camera (`cablerepro.real.RealRig`),
                          opened from its calibration file; options: those of
                          `cablerepro.real.open_rig` (port, baud, ids, camera, arm_only, ...)
    "import:<module>:<callable>"
                          any other `Rig`: `callable(**options)` from an importable module

The emulated arm of the tests is a real rig whose calibration file names the emulator's
port: "real:<its calibration>" with the software camera as the `camera` option
(`cablerepro.real.synthetic.EmulatedSetup.rig_options`).
"""

from __future__ import annotations

import importlib

from .rig import Rig

SPEC_FORMS = ("sim:<level>", "real:<path to rig.json>", "import:<module>:<callable>")


def _bad_spec(spec, why: str) -> ValueError:
    from .simconfig import NOISE_LEVELS

    return ValueError(f"bad rig spec {spec!r} ({why}); the known forms are "
                      f"{', '.join(repr(f) for f in SPEC_FORMS)}, with <level> one of "
                      f"{list(NOISE_LEVELS)}")


def check_spec(spec: str) -> tuple[str, str]:
    """(kind, argument) of a spec of a known form: ("sim", <level>), ("real", <path>) or
    ("import", "<module>:<callable>"); a ValueError naming the forms otherwise."""
    if not isinstance(spec, str):
        raise _bad_spec(spec, "not a string")
    kind, sep, rest = spec.partition(":")
    if not sep or not rest:
        raise _bad_spec(spec, "no '<kind>:' prefix and argument")
    if kind == "sim":
        from .simconfig import NOISE_LEVELS

        if rest not in NOISE_LEVELS:
            raise _bad_spec(spec, f"no noise level {rest!r}")
    elif kind == "import":
        module, sep, attr = rest.partition(":")
        if not sep or not module or not attr:
            raise _bad_spec(spec, "an import spec needs '<module>:<callable>'")
    elif kind != "real":
        raise _bad_spec(spec, f"no rig kind {kind!r}")
    return kind, rest


def make_rig(spec: str, **options) -> Rig:
    """The rig named by `spec` (module docstring), built with `options`; the real rig comes
    back opened (torque on).  A spec of no known form raises ValueError naming the forms."""
    kind, rest = check_spec(spec)
    if kind == "sim":
        from .sim import SimRig
        from .simconfig import sim_config

        seed = options.pop("seed", 0)
        return SimRig(config=sim_config(rest, **options), seed=seed)
    if kind == "real":
        from . import real

        return real.open_rig(rest, **options)
    module, _, attr = rest.partition(":")
    rig = getattr(importlib.import_module(module), attr)(**options)
    if not isinstance(rig, Rig):
        raise TypeError(f"{spec!r} made a {type(rig).__name__}, not a cablerepro.rig.Rig")
    return rig
