"""Properties of the planners on the trained full-scale model that the book reads."""

import numpy as np
import pytest

from cablerepro import paths, pipeline, store
from cablerepro.config import FULL
from cablerepro.episodes import make_episode
from cablerepro.models import load_checkpoint
from cablerepro.optimisers import g1, plan
from cablerepro.rigfactory import make_rig


@pytest.fixture(scope="module")
def trained():
    path = pipeline.existing_model(FULL)  # the model the book uses (not a comparison model)
    assert path.parent == paths.RESULTS and path.name in store.read_manifest(), \
        "no committed full-scale model in data/results (make reproduce)"
    net, meta = load_checkpoint(path)
    assert meta["arch"] == FULL.model_arch
    return net, meta


def test_training_improved_the_validation_loss(trained):
    _, meta = trained
    val = [h["val_loss"] for h in meta["history"]]
    assert min(val) < val[0]


@pytest.mark.parametrize("index", [0, 1, 2])
def test_g1_grows_with_sigma2_for_a_fixed_mu(trained, index):
    net, _ = trained
    ep = make_episode(make_rig("sim:default"), FULL, 50_000 + index)
    mu = plan("bbo", net, ep.image_t, ep.joints_t, ep.image_target, FULL, seed=index,
              n_trials=150).joints_deg
    values = [g1(net, ep.image_t, ep.joints_t, ep.image_target, mu, s2, m=200, seed=0)
              for s2 in (0.0, 0.05, 0.2, 0.5)]
    assert np.all(np.diff(values) > 0), values
