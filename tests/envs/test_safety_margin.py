"""env.attitude_margin_deg / env.airspeed_margin: a training-time safety margin on the limits."""

from __future__ import annotations

import math

import pytest
import torch

from cz150_marl.envs import EnvConfig, GameCore
from cz150_marl.evaluation.trials import make_core
from cz150_marl.physics import state as S


def test_margin_ends_training_episodes_inside_the_limits() -> None:
    """env.attitude_margin_deg / airspeed_margin: the training core terminates that far inside
    the roll / pitch / airspeed limits; evaluation's core (make_core) keeps the real limits."""

    def terminated(cfg: EnvConfig, core_of=GameCore) -> list[bool]:
        core = core_of(cfg) if core_of is GameCore else core_of(cfg, "none")
        st = core.initial_state(torch.arange(4), torch.zeros(4, dtype=torch.long))
        x = st["x"].clone()
        x[0, S.EULER.start] = math.radians(80.0)      # roll 80 deg: inside 85, beyond 85 - 10
        x[1, S.EULER.start + 1] = math.radians(53.0)  # pitch 53 deg: inside 60, beyond 60 - 10
        speed = x[2, S.VEL].norm()
        x[2, S.VEL] *= 9.0 / speed                     # airspeed 9 m/s: above 8, below 8 + 2
        st["x"] = x
        _, out = core.step_eager(st, torch.zeros(4, 4))
        return out["terminated"].reshape(-1).tolist()

    quiet = EnvConfig.quiet()
    assert terminated(quiet) == [False, False, False, False]
    margin = quiet.replace(attitude_margin_deg=10.0, airspeed_margin=2.0)
    assert terminated(margin) == [True, True, True, False]
    # evaluation (and the learning curve's validation trials) fly the real limits
    assert terminated(margin, make_core) == [False, False, False, False]
    for bad in ({"attitude_margin_deg": -1.0}, {"attitude_margin_deg": 60.0},
                {"airspeed_margin": -0.5}, {"airspeed_margin": 32.0}):
        with pytest.raises(ValueError, match="env.attitude_margin_deg|env.airspeed_margin"):
            EnvConfig(**bad)


def test_end_cause_names_the_first_limit_broken() -> None:
    """out["end_cause"]: 0 while flying, else 1 + the END_CAUSES index of the limit broken
    (the first in that order when several are)."""
    from cz150_marl.envs.core import END_CAUSES

    core = GameCore(EnvConfig.quiet())
    st = core.initial_state(torch.arange(6), torch.zeros(6, dtype=torch.long))
    x = st["x"].clone()
    x[1, S.EULER.start] = math.radians(95.0)              # roll
    x[2, S.EULER.start + 1] = math.radians(70.0)          # pitch
    x[3, S.VEL] *= 5.0 / x[3, S.VEL].norm()               # airspeed below 8 m/s
    x[4, S.POS.start + 2] -= 80.0                         # 80 m above the path
    x[5, S.EULER.start] = math.radians(95.0)              # roll and pitch: roll comes first
    x[5, S.EULER.start + 1] = math.radians(70.0)
    st["x"] = x
    _, out = core.step_eager(st, torch.zeros(6, 4))
    names = ("none", *END_CAUSES)
    got = [names[int(c)] for c in out["end_cause"]]
    assert got == ["none", "roll", "pitch", "airspeed_low", "path_error", "roll"]
    assert (out["end_cause"] > 0).tolist() == out["terminated"].tolist()
