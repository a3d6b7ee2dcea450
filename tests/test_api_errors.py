"""The Python API raises chac's ConfigError, naming the argument, for what the red team found
surfacing as AttributeError, KeyError, torch's state_dict errors or silent acceptance."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from conftest import tiny_args

from chac import CHAC, HAC
from chac.cli import main
from chac.config import ConfigError

SMALL = {"train_episodes": 2, "test_episodes": 1, "pretrain_episodes": 1, "updates": 2, "quiet": True}


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    """A CHAC (eta 0.5) model saved by save(), and a run directory with its best.pt."""
    root = tmp_path_factory.mktemp("api")
    model = CHAC(eta=0.5, seed=0, run_dir=str(root / "m"), **SMALL)
    model.learn(total_episodes=2)
    path = model.save(root / "model.pt")
    run = root / "run"
    assert main(["train", "--run-dir", str(run), "--epochs", "1", "--quiet", *tiny_args()]) == 0
    return path, run / "checkpoints" / "best.pt"


def test_a_factory_that_returns_no_env_is_named():
    with pytest.raises(ConfigError, match="CHAC: the function given as env returned None"):
        CHAC(lambda: None)


def test_best_pt_loads_for_acting(saved):
    _, best = saved
    model = CHAC.load(best)
    obs, _ = model._trainer.env.reset(seed=0)
    action, _ = model.predict(obs)
    assert action.shape == model.hierarchy.spec.action_low.shape and np.isfinite(action).all()


@pytest.mark.parametrize(
    "changes",
    [{"hidden": (32,)}, {"levels": 3, "time_scales": (3, 3, 3)}, {"env": "chac/AntFourRooms-v0"}],
)
def test_a_load_that_does_not_fit_the_saved_networks_is_a_config_error(saved, changes):
    path, _ = saved
    env = changes.pop("env", None)
    with pytest.raises(ConfigError, match="CHAC.load: .* does not fit"):
        CHAC.load(path, env=env, **changes)


def test_hac_load_refuses_a_chac_checkpoint(saved):
    path, _ = saved
    with pytest.raises(
        ConfigError, match="HAC.load: .* holds a CHAC model .eta 0.5.; load it with CHAC.load"
    ):
        HAC.load(path)
    assert CHAC.load(path).config.eta == 0.5


def test_predict_refuses_a_non_bool_deterministic_and_non_finite_observations(saved):
    path, _ = saved
    model = CHAC.load(path)
    obs, _ = model._trainer.env.reset(seed=0)
    with pytest.raises(ConfigError, match="deterministic must be True or False, got 'yes'"):
        model.predict(obs, deterministic="yes")
    for bad in (np.nan, np.inf):
        broken = {**obs, "observation": np.full_like(obs["observation"], bad)}
        with pytest.raises(ConfigError, match=r"observation\['observation'\] holds NaN or inf"):
            model.predict(broken)


@pytest.mark.parametrize(
    ("options", "said"),
    [
        ({"batch_size": 0}, "CHAC: batch_size must be positive, got 0"),
        ({"time_scales": (3,)}, "CHAC: time_scales needs one value per level"),
        ({"curiosity_norm": "x"}, "CHAC: curiosity_norm must be one of history"),
    ],
)
def test_an_api_error_names_the_keyword_argument_not_the_flag(options, said):
    """A red-team finding: CHAC(batch_size=0) said "--batch-size must be positive"."""
    with pytest.raises(ConfigError) as raised:
        CHAC("chac/PointFourRooms-v0", **options)
    assert str(raised.value).startswith(said) and "--" not in str(raised.value)


def test_load_names_the_keyword_argument_too(saved):
    with pytest.raises(ConfigError, match=r"^CHAC.load: batch_size must be positive, got 0$"):
        CHAC.load(saved[0], batch_size=0)


# --- the Python API -------------------------------------------------------------------------------
def _model(tmp_path: Path) -> CHAC:
    return CHAC(eta=0.5, seed=0, run_dir=str(tmp_path / "m"), train_episodes=1, quiet=True)


def _observation(model: CHAC, first: float | complex) -> dict[str, np.ndarray]:
    obs, _ = model._trainer.env.reset(seed=0)
    obs = {
        k: np.asarray(v, dtype=np.complex128 if isinstance(first, complex) else np.float64)
        for k, v in obs.items()
    }
    obs["observation"][0] = first
    return obs


def test_predict_refuses_a_value_beyond_float32_naming_the_argument(tmp_path):
    model = _model(tmp_path)
    with pytest.raises(
        ConfigError, match=r"predict: observation\['observation'\] holds 1e\+308, beyond float32"
    ):
        model.predict(_observation(model, 1e308))
    action, _ = model.predict(_observation(model, 1e30))  # finite in float32, beyond the space: as given
    assert np.isfinite(action).all()
    with pytest.raises(ConfigError, match=r"observation\['observation'\] must be real numbers"):
        model.predict(_observation(model, 1 + 2j))


def test_predict_never_returns_a_non_finite_action(tmp_path):
    model = _model(tmp_path)
    actors = [level.actor for level in model.hierarchy.levels]
    saved = [{k: v.clone() for k, v in actor.state_dict().items()} for actor in actors]
    generator = torch.Generator().manual_seed(0)
    with torch.no_grad():
        for actor in actors:  # weights of +-1e30: the hidden layers overflow, and inf - inf is NaN
            for p in actor.parameters():
                p.copy_(torch.where(torch.rand(p.shape, generator=generator) < 0.5, 1e30, -1e30))
    with pytest.raises(ConfigError, match=r"the action for observation\['observation'\] .* is not finite"):
        model.predict(_observation(model, 0.5))
    for actor, state in zip(actors, saved, strict=True):
        actor.load_state_dict(state)
    assert np.isfinite(model.predict(_observation(model, 0.5))[0]).all()  # the env starts afresh


def test_save_to_a_directory_is_a_config_error(tmp_path):
    model = _model(tmp_path)
    for path in ("/", tmp_path):
        with pytest.raises(ConfigError, match="save: path must name a file, not a directory"):
            model.save(path)
