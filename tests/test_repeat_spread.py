"""floors.repeat_spread: one command repeated from one restored state (Fig. 1)."""

import numpy as np
import pytest

from cablerepro.studies.floors import repeat_spread


@pytest.fixture(scope="module")
def spread():
    return repeat_spread(("zero", "high"), repeats=3, seed=4, warmup_moves=1)


def test_zero_noise_repeats_are_identical(spread):
    z = spread["zero"]
    assert z.identical
    assert z.images.shape[0] == 3 and z.w2.shape == (3,) and z.w1.shape == (3,)
    np.testing.assert_allclose(z.w2, 0.0, atol=1e-6)
    assert z.rms_mm == pytest.approx(0.0, abs=1e-3)


def test_noise_makes_repeats_differ(spread):
    h = spread["high"]
    assert not h.identical
    assert np.isfinite(h.w2).all() and (h.w2 >= 0).all()
    assert h.mean_w2 > spread["zero"].mean_w2
    # the RMS shift is the root of the mean W2^2, and W1 <= sqrt(W2^2) pair by pair
    assert h.rms_mm == pytest.approx(np.sqrt(np.mean(h.w2)))
    assert (h.w1 <= np.sqrt(h.w2) + 1e-6).all()


def test_same_state_and_command_for_every_level(spread):
    np.testing.assert_array_equal(spread["zero"].command, spread["high"].command)
    np.testing.assert_array_equal(spread["zero"].joints_start, spread["high"].joints_start)


def test_the_command_is_one_joint_target_and_the_state_may_be_the_reset_itself():
    from cablerepro.kinematics import JOINT_LIMIT_DEG

    s = repeat_spread(("zero",), repeats=2, seed=1, warmup_moves=0)["zero"]
    assert s.command.shape == (3,) and s.command.dtype == np.float64
    assert (np.abs(s.command) <= JOINT_LIMIT_DEG).all()
    assert s.joints_start.shape == (3,) and (np.abs(s.joints_start) <= JOINT_LIMIT_DEG).all()


@pytest.mark.parametrize("kwargs, word", [({"repeats": 1}, "repeats"),
                                          ({"levels": ("loud",)}, "noise level"),
                                          ({"levels": ()}, "noise level"),
                                          ({"warmup_moves": -1}, "warmup")])
def test_bad_input_named(kwargs, word):
    with pytest.raises(ValueError, match=word):
        repeat_spread(**kwargs)


def test_the_pages_noise_floor_is_measured_once_and_kept(tmp_path, monkeypatch):
    from cablerepro import pipeline
    from cablerepro.config import QUICK
    from cablerepro.studies import floors

    monkeypatch.setenv("CABLEREPRO_CACHE", str(tmp_path))
    calls = []
    real = floors.noise_floor_mse

    def counted(*args, **kwargs):
        calls.append(kwargs)
        return real(*args, **kwargs)

    monkeypatch.setattr(floors, "noise_floor_mse", counted)
    first = pipeline.noise_floor(QUICK)
    assert pipeline.noise_floor(QUICK) == first and len(calls) == 1
    assert first == (real(QUICK.sim_noise, n_states=6, repeats=8, seed=QUICK.seed), 6)
