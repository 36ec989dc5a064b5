"""The left-right mirror of the game (``cz150_marl.envs.channels.mirror_map``) and the
mirror-averaged policy built on it (``MirrorPolicyNet``, ``train.mirror_policy``)."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from cz150_marl.aircraft import AircraftParams
from cz150_marl.disturbances import DisturbanceConfig
from cz150_marl.envs import EnvConfig, GameCore
from cz150_marl.envs.channels import (
    ACTION_MIRROR,
    MIRRORED_CHANNELS,
    TRACKING_NAMES,
    aircraft_obs_names,
    mirror_map,
)
from cz150_marl.physics import state as S
from cz150_marl.training.models import (
    EnsemblePolicyNet,
    GaussianPolicyNet,
    MirrorPolicyNet,
    load_policy,
    policy_net_from_blob,
    save_policy,
)


def _symmetric_aircraft() -> AircraftParams:
    """The CZ-150 without its three small lateral offsets (C_Y0, C_L0, C_N0): exactly
    symmetric about its plane of symmetry."""
    p = AircraftParams()
    return dataclasses.replace(p, aero=dataclasses.replace(p.aero, cy_0=0.0, cl_0=0.0,
                                                           cn_0=0.0))


def _mirror_pattern(core: GameCore, i: int) -> int:
    kappa, gamma = core.bank.patterns[i]
    return core.bank.patterns.index((-kappa, gamma))


def _mirror_state(core: GameCore, st: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """The physical mirror of a calm-air state about the vertical plane through the start of
    its path along the start heading (every path starts straight)."""
    known = {"x", "turb", "wind", "delta_c", "cmd_prev", "cmd_queue", "delay", "pattern", "s",
             "t", "key", "seed", "episode", "integ", "path_bias", "trim_bias"}
    assert set(st) <= known, f"a state entry this test does not mirror: {set(st) - known}"
    b = st["x"].shape[0]
    start = core.bank.lookup(st["pattern"], torch.zeros(b, dtype=core.dtype))
    psi0 = start.psi
    d = torch.stack((torch.cos(psi0), torch.sin(psi0)), -1)
    refl = 2 * d.unsqueeze(-1) * d.unsqueeze(-2) - torch.eye(2, dtype=core.dtype)
    x = st["x"].clone()
    p0 = start.position[:, :2]
    x[:, 0:2] = p0 + (refl @ (st["x"][:, 0:2] - p0).unsqueeze(-1)).squeeze(-1)
    x[:, 4] = -x[:, 4]  # v
    x[:, 6] = -x[:, 6]  # phi
    x[:, S.PSI] = 2 * psi0 - x[:, S.PSI]
    x[:, 9] = -x[:, 9]  # p
    x[:, 11] = -x[:, 11]  # r
    x[:, 13:15] = -x[:, 13:15]  # dA, dR actuator states
    flip_cmd = torch.tensor(ACTION_MIRROR, dtype=core.dtype)
    out = dict(st, x=x, cmd_prev=st["cmd_prev"] * flip_cmd, cmd_queue=st["cmd_queue"] * flip_cmd,
               pattern=torch.tensor([_mirror_pattern(core, int(i)) for i in st["pattern"]]))
    assert not st["wind"].abs().any() and not st["turb"].abs().any()
    assert not st["delta_c"].abs().any()
    if "integ" in st:
        names = [TRACKING_NAMES[i] for i in core.integral_index]
        out["integ"] = st["integ"] * torch.tensor(
            [-1.0 if f"int_{n}" in MIRRORED_CHANNELS else 1.0 for n in names], dtype=core.dtype)
    return out


def _calm_config(**kw) -> EnvConfig:
    calm = DisturbanceConfig(wind=False, turbulence=False, sensor_noise=False, max_delay=0)
    return EnvConfig(uncertainty="none", disturbances=calm, dtype="float64", **kw)


@pytest.mark.parametrize("extra", [{}, {"integral_channels": ("V_r", "cross", "down"),
                                        "air_data": True, "path_preview": True}])
def test_the_observation_of_the_mirrored_flight_is_the_mirrored_observation(extra) -> None:
    """Fly a flight and its physical mirror (mirrored start, mirrored path, mirrored actions)
    side by side on the symmetric aircraft: every observation channel of the mirror is
    ``mirror_map`` of the flight's, through a turn entry. This checks each channel's sign."""
    core = GameCore(_calm_config(**extra), _symmetric_aircraft())
    names = core.aircraft_obs_names
    mid, half = core.cmd_mid.tolist(), core.cmd_half.tolist()
    sign, offset = (torch.tensor(v, dtype=core.dtype) for v in mirror_map(names, mid, half))
    # the margins' limits are not exactly symmetric (|mid| < 1 % of the range): compared apart
    margin = torch.tensor([n.startswith("margin_") for n in names])
    patterns = torch.tensor([0, 7, 13, 19])
    st, _ = core.fresh(torch.arange(4) + 5, torch.zeros(4, dtype=torch.long), pattern=patterns)
    x = st["x"].clone()  # an offset start: cross-track, bank, sideslip, yaw rate
    x[:, 1] += torch.tensor([3.0, -2.0, 1.0, -4.0], dtype=core.dtype)
    x[:, 4] += 0.5
    x[:, 6] += torch.tensor([0.1, -0.2, 0.05, 0.15], dtype=core.dtype)
    x[:, 11] += 0.05
    st = dict(st, s=core.bank.project(st["pattern"], st["s"], x[:, S.POS]), x=x)
    mst = _mirror_state(core, st)
    gen = torch.Generator().manual_seed(0)
    flip = torch.tensor(ACTION_MIRROR, dtype=core.dtype)
    kappa_seen = torch.zeros(4, dtype=torch.bool)
    for k in range(260):
        o, mo = core.observe(st)["aircraft"], core.observe(mst)["aircraft"]
        want = (o * sign + offset).clamp(-1, 1)
        torch.testing.assert_close(mo[:, ~margin], want[:, ~margin], atol=2e-6, rtol=0,
                                   msg=lambda m, k=k: f"step {k}: {m}")
        torch.testing.assert_close(mo[:, margin], want[:, margin], atol=0.03, rtol=0)
        kappa_seen |= core.observe(st)["kappa"] != 0
        a = 0.2 * (2 * torch.rand(4, 4, generator=gen, dtype=core.dtype) - 1)
        st, _ = core.step(st, a, None)
        mst, _ = core.step(mst, a * flip, None)
    assert kappa_seen[1:].all(), "the flights did not reach a turn"


def test_mirror_map_is_an_involution_and_names_known_channels() -> None:
    every = aircraft_obs_names("ground_velocity", TRACKING_NAMES, True, True, True)
    assert MIRRORED_CHANNELS <= set(every)
    mid, half = (-0.04, -0.004, -0.001, 103.0), (0.41, 0.48, 0.48, 54.7)
    sign, offset = (torch.tensor(v) for v in mirror_map(every, mid, half))
    o = 1.6 * torch.rand(50, len(every)) - 0.8
    torch.testing.assert_close((o * sign + offset) * sign + offset, o)
    assert sign[every.index("err_q")] == 1 and sign[every.index("err_p")] == -1
    assert offset[every.index("dA_cmd_prev")] == pytest.approx(2 * 0.004 / 0.48)
    assert offset[every.index("dE_cmd_prev")] == 0.0
    with pytest.raises(ValueError, match="one entry per command channel"):
        mirror_map(every, mid[:3], half)


def _net(obs_dim: int = 30, seed: int = 0) -> GaussianPolicyNet:
    torch.manual_seed(seed)
    net = GaussianPolicyNet(obs_dim, 4, log_std_init=-1.0)
    for p in net.mean.parameters():  # a net that does not already answer nearly 0
        p.data.normal_(0.0, 0.5)
    return net


def test_the_mirror_averaged_policy_is_equivariant_and_saves(tmp_path) -> None:
    env = EnvConfig()
    base = _net(len(env.aircraft_obs_names))
    net = MirrorPolicyNet.for_env(base, env, AircraftParams())
    m = net.mean
    o = 1.4 * torch.rand(64, base.obs_dim) - 0.7
    mo = o * m.obs_sign + m.obs_offset
    with torch.no_grad():
        torch.testing.assert_close(net.mean(mo), net.mean(o) * m.act_sign)  # A pi(M o)
        half = 0.5 * (base.mean(o) + m.act_sign * base.mean(mo.clamp(-1, 1)))
        torch.testing.assert_close(net.mean(o), half)
        assert not torch.allclose(net.mean(o), base.mean(o))
        loc, std = net(o)
        torch.testing.assert_close(std, base.log_std.exp().expand_as(loc))
    save_policy(tmp_path / "p.pt", net, {"iteration": 3})
    back = load_policy(tmp_path / "p.pt")
    assert isinstance(back.net, MirrorPolicyNet)
    torch.testing.assert_close(back(o), net.mean(o).detach())
    with pytest.raises(ValueError, match="mirror-averaged already"):
        MirrorPolicyNet(net, m.obs_sign, m.obs_offset, m.act_sign)
    with pytest.raises(ValueError, match="observation mirror needs"):
        MirrorPolicyNet(base, m.obs_sign[:-1], m.obs_offset, m.act_sign)


def test_an_ensemble_is_mirror_averaged_as_one_net(tmp_path) -> None:
    env = EnvConfig()
    d = len(env.aircraft_obs_names)
    ens = EnsemblePolicyNet([_net(d, 0), _net(d, 1)])
    net = MirrorPolicyNet.for_env(ens, env, AircraftParams())
    assert net.members is ens.members
    save_policy(tmp_path / "e.pt", net, {})
    blob = torch.load(tmp_path / "e.pt", weights_only=False)
    assert blob["mirror"] and blob["members"] == 2
    back = policy_net_from_blob(blob)
    o = 1.4 * torch.rand(8, d) - 0.7
    torch.testing.assert_close(back.mean(o), net.mean(o))
