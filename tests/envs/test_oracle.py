"""The oracle channels (``env.oracle_delta_c``): a diagnostic in which the aircraft observes the
true Delta_C, last, and which the ONNX export refuses."""

from __future__ import annotations

import pytest
import torch

from cz150_marl.envs import EnvConfig, GameCore
from cz150_marl.envs.channels import ORACLE_NAMES


def test_bad_config_raises() -> None:
    with pytest.raises(ValueError, match="oracle_delta_c must be"):
        EnvConfig(oracle_delta_c="yes")


def test_the_true_delta_c_comes_last_and_follows_the_game() -> None:
    core = GameCore(EnvConfig(uncertainty="adversarial", oracle_delta_c=True,
                              path_preview=True, dtype="float64"))
    plain = GameCore(EnvConfig(uncertainty="adversarial", path_preview=True, dtype="float64"))
    assert core.aircraft_obs_names[-6:] == ORACLE_NAMES
    assert core.aircraft_obs_names[-9:-6] == ("next_kappa", "next_gamma", "to_next")
    assert EnvConfig(oracle_delta_c=True).interface_key() != EnvConfig().interface_key()
    state, obs = core.fresh(torch.arange(4), torch.zeros(4, dtype=torch.long))
    gen = torch.Generator().manual_seed(1)
    for _ in range(3):
        torch.testing.assert_close(obs["aircraft"][:, -6:],
                                   core.process.normalise(state["delta_c"]))
        torch.testing.assert_close(obs["aircraft"][:, :-6], plain.observe(state)["aircraft"])
        adv = 2 * torch.rand(4, 6, generator=gen, dtype=torch.float64) - 1
        state, obs = core.step(state, torch.zeros(4, 4, dtype=torch.float64), adv)
    assert core.raw_observation(state, obs).shape == (4, core.obs_dim["aircraft"])


def test_export_refuses_an_oracle_run(tmp_path) -> None:
    import dataclasses

    import yaml

    from cz150_marl.export import ExportError, load_run
    from cz150_marl.training.config import RunConfig

    cfg = RunConfig()
    cfg = dataclasses.replace(cfg, env=cfg.env.replace(oracle_delta_c=True))
    (tmp_path / "config.yaml").write_text(yaml.safe_dump(cfg.to_dict()))
    with pytest.raises(ExportError, match="oracle_delta_c"):
        load_run(tmp_path)
