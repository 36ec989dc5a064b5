"""Tests of the switched UIC baseline: plants, the shipped controller set, the batched policy and
nonlinear closed-loop flights in the native env (docs/uic.md, "Flights, design search,
departures").

The shipped set (``cz150_marl/baselines/data/uic_controllers.npz``) is rebuilt by
``python -m cz150_marl.baselines.uic synthesize``; these tests only load it.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from cz150_marl.baselines.uic import DEFAULT_SET, SwitchedUIC, load_controller_set, load_uic_policy
from cz150_marl.baselines.uic.certification import certificate_level, lower_bound, verify
from cz150_marl.baselines.uic.plants import (
    MEAS_NAMES,
    UIC_STATE_NAMES,
    Z_NAMES,
    build_plant,
    lambda_matrix,
)
from cz150_marl.baselines.uic.synthesis import synthesize
from cz150_marl.baselines.uic.systems import Plant, UICController, closed_loop
from cz150_marl.paths import GAMMA_CON, K_CON

needs_set = pytest.mark.skipif(not DEFAULT_SET.exists(), reason="shipped UIC set not built")


@pytest.fixture(scope="module")
def cset() -> dict:
    return load_controller_set()


@pytest.fixture(scope="module")
def plants(cset: dict) -> dict[tuple[float, float], Plant]:
    """Freshly built plants with the design each shipped model was synthesised for."""
    from cz150_marl.baselines.uic import model_plant_options

    return {(float(cset["kappa"][m]), float(cset["gamma"][m])):
            build_plant(float(cset["kappa"][m]), float(cset["gamma"][m]),
                        **model_plant_options(cset, m))[0]
            for m in range(len(cset["kappa"]))}


def _ctrl(cs: dict, m: int) -> UICController:
    return UICController(AK=cs["AK"][m], BK=cs["BK"][m], CK=cs["CK"][m], DK=cs["DK"][m],
                         xi_min=float(cs["xi_min"][m]), xi=float(cs["xi"][m]),
                         level_target=float(cs["level_target"][m]), P=cs["P"][m])


# ------------------------------------------------------------------------------------------------
# plants
# ------------------------------------------------------------------------------------------------
def test_plant_layout_and_lambda() -> None:
    p, info = build_plant(0.02, 0.11)
    assert p.dims == {"n": 16, "nd": 13, "nu": 4, "nz": 14, "ny": 10, "nx0": 5}
    lam = lambda_matrix()
    # Lambda's printed nonzeros fall on r, phi, theta, dE, dT in the UIC state order
    assert [UIC_STATE_NAMES[i] for i in np.nonzero(lam)[0]] == ["r", "phi", "theta", "dE", "dT"]
    assert np.allclose(lam[np.nonzero(lam)], [0.1, 0.5, 0.5, 0.2, 0.2])
    assert np.all(p.D12 == 0)
    # positions: path frame x, y and height h = -down are measured directly
    for name in ("x", "y", "h", "psi"):
        row = p.C2[MEAS_NAMES.index(name)]
        assert row[UIC_STATE_NAMES.index(name)] == 1 and np.count_nonzero(row) == 1
    # z weights: 0.2 on positions, 5 on actuators
    assert p.C1[Z_NAMES.index("h"), UIC_STATE_NAMES.index("h")] == pytest.approx(0.2)
    assert p.C1[Z_NAMES.index("dT"), UIC_STATE_NAMES.index("dT")] == pytest.approx(5.0)
    # T: signed rotation of the positions, dT in units of the throttle command range
    t = info.transform.copy()
    i_dt = UIC_STATE_NAMES.index("dT")
    assert t[i_dt, 15] == pytest.approx(1.0 / info.throttle_scale)
    assert 100.0 < info.throttle_scale < 120.0
    t[i_dt, 15] = 1.0
    assert np.allclose(t @ t.T, np.eye(16))


def test_delta_c_disturbance_channels() -> None:
    """delta_c_weight > 0 appends Delta_C (6) to d: B1 = B_dc * weight * bound, no D terms."""
    from cz150_marl.aircraft import AircraftParams

    p0, info = build_plant(0.0, 0.0)
    p1, _ = build_plant(0.0, 0.0, delta_c_weight=2.0)
    assert p1.dims["nd"] == 19
    assert np.array_equal(p1.B1[:, :13], p0.B1) and np.array_equal(p1.D21[:, :13], p0.D21)
    assert np.all(p1.D21[:, 13:] == 0) and np.all(p1.D11[:, 13:] == 0)
    bound = np.array(AircraftParams().uncertainty.delta_max)
    # the roll-moment coefficient drives the roll rate p
    col = p1.B1[:, 13 + 3] / (2.0 * bound[3])
    assert abs(col[UIC_STATE_NAMES.index("p")]) == pytest.approx(np.abs(col[:3]).max())


def test_design_options_noise_factor_and_pwm_surface_units() -> None:
    """noise_factors scales one measurement's noise weight; surface_units="pwm" expresses the
    surface states per ms of PWM (the authors' units), leaving the input-output map alone."""
    from cz150_marl.baselines.uic.plants import surface_scales
    from cz150_marl.trim import trim

    p0, info0 = build_plant(0.02, 0.0)
    p1, _ = build_plant(0.02, 0.0, noise_factors={"psi": 3.0})
    row = MEAS_NAMES.index("psi")
    i = 3 + row
    assert p1.D21[row, i] == pytest.approx(3.0 * p0.D21[row, i])
    mask = np.ones(p0.D21.shape, dtype=bool)
    mask[:, i] = False
    assert np.array_equal(p1.D21[mask], p0.D21[mask]) and np.array_equal(p1.B1, p0.B1)
    with pytest.raises(ValueError, match="unknown measurement"):
        build_plant(0.0, 0.0, noise_factors={"beta": 2.0})
    with pytest.raises(ValueError, match="positive"):
        build_plant(0.0, 0.0, noise_factors={"psi": 0.0})

    p2, info2 = build_plant(0.02, 0.0, surface_units="pwm")
    sc = surface_scales(trim(0.02, 0.0, 21.0).delta_cmd)
    assert np.all((sc > 0.9) & (sc < 2.5))  # rad per ms of PWM near the trim
    for k, name in enumerate(("dE", "dA", "dR")):
        j = UIC_STATE_NAMES.index(name)
        assert info2.transform[j, j] == pytest.approx(1.0 / sc[k])
    # same physical system: equal transfer from u to y (Markov parameters)
    for k in range(4):
        m0 = p0.C2 @ np.linalg.matrix_power(p0.A, k) @ p0.B2
        m2 = p2.C2 @ np.linalg.matrix_power(p2.A, k) @ p2.B2
        np.testing.assert_allclose(m2, m0, rtol=1e-9, atol=1e-12)
    with pytest.raises(ValueError, match="surface_units"):
        build_plant(0.0, 0.0, surface_units="deg")

    # z_weights replaces single performance weights: only that row of C1 (and D11) changes
    from cz150_marl.baselines.uic.plants import Z_NAMES, Z_WEIGHTS

    p3, _ = build_plant(0.02, 0.0, z_weights={"p": 1.0, "dA": 2.0})
    for name, w in (("p", 1.0), ("dA", 2.0)):
        r = Z_NAMES.index(name)
        np.testing.assert_allclose(p3.C1[r], p0.C1[r] * (w / Z_WEIGHTS[r]), rtol=1e-12)
    keep = [r for r, n in enumerate(Z_NAMES) if n not in ("p", "dA")]
    assert np.array_equal(p3.C1[keep], p0.C1[keep]) and np.array_equal(p3.D11, p0.D11)
    assert np.array_equal(p3.A, p0.A) and np.array_equal(p3.D21, p0.D21)
    with pytest.raises(ValueError, match="unknown output"):
        build_plant(0.0, 0.0, z_weights={"beta": 1.0})
    with pytest.raises(ValueError, match="positive"):
        build_plant(0.0, 0.0, z_weights={"p": -1.0})


def test_cli_accepts_negative_grid_points(tmp_path, monkeypatch) -> None:
    """``--models -0.012,0`` is a value, not an option flag (argparse alone would reject it)."""
    from cz150_marl.baselines.uic import cli

    seen = {}

    def fake(args):
        seen.update(models=cli._parse_models(args.models),
                    noise=cli._parse_noise_factors(args.noise_factor),
                    z=cli._parse_z_weights(args.z_weight))
        return 0

    monkeypatch.setattr(cli, "_cmd_synthesize", fake)
    assert cli.main(["synthesize", "--out", str(tmp_path), "--models", "-0.012,0",
                     "0.02,-0.21", "--noise-factor", "psi=3", "--z-weight", "p=1",
                     "--z-weight", "r=2"]) == 0
    assert [(m[2], m[3]) for m in seen["models"]] == [(-0.012, 0.0), (0.02, -0.21)]
    assert seen["noise"] == {"psi": 3.0}
    assert seen["z"] == {"p": 1.0, "r": 2.0}
    with pytest.raises(SystemExit):
        cli._parse_noise_factors(["psi"])
    with pytest.raises(SystemExit, match="z-weight"):
        cli._parse_z_weights(["q=0"])


def test_cli_design_defaults_are_the_shipped_design(tmp_path, monkeypatch) -> None:
    """``synthesize`` without design flags rebuilds the shipped set's design; ``--paper-design``
    gives the appendix's; explicit items apply on top of either."""
    from cz150_marl.baselines import uic
    from cz150_marl.baselines.uic import cli, design

    seen = []
    monkeypatch.setattr(cli, "_cmd_synthesize", lambda a: seen.append(cli._design_options(a)) or 0)
    base = ["synthesize", "--out", str(tmp_path)]
    assert uic.main(base) == 0
    assert uic.main(base + ["--paper-design"]) == 0
    assert uic.main(base + ["--paper-design", "--z-weight", "p=1", "--delta-c-weight", "2"]) == 0
    assert uic.main(base + ["--z-weight", "dR=2", "--noise-factor", "psi=1"]) == 0
    assert uic.main(base + ["--z-weight-at", "-0.02,0.21:p=3", "--z-weight-at=0,0:dA=4"]) == 0
    shipped, paper, paper_p, tweaked, at = seen
    assert shipped == {"delta_c_weight": uic.DESIGN_DELTA_C_WEIGHT,
                       "noise_factors": uic.DESIGN_NOISE_FACTORS,
                       "z_weights": uic.DESIGN_Z_WEIGHTS, "z_weights_at": {}}
    assert paper == {"delta_c_weight": 0.0, "noise_factors": {}, "z_weights": {},
                     "z_weights_at": {}}
    assert paper_p == {"delta_c_weight": 2.0, "noise_factors": {}, "z_weights": {"p": 1.0},
                       "z_weights_at": {}}
    assert tweaked["z_weights"] == {**uic.DESIGN_Z_WEIGHTS, "dR": 2.0}
    assert tweaked["noise_factors"] == {"psi": 1.0}
    assert at["z_weights_at"] == {(-0.02, 0.21): {"p": 3.0}, (0.0, 0.0): {"dA": 4.0}}
    opts = design._plant_options(at)
    assert opts["z_weights_at"] == {"-0.02,0.21": {"p": 3.0}, "0,0": {"dA": 4.0}}
    assert design._resolve_plant_options(opts, -0.02, 0.21)["z_weights"] == {
        **uic.DESIGN_Z_WEIGHTS, "p": 3.0}
    assert design._resolve_plant_options(opts, 0.02, 0.21)["z_weights"] == uic.DESIGN_Z_WEIGHTS
    # the shipped set was designed with exactly these defaults, every model alike
    cs = uic.load_controller_set()
    assert cs["meta"]["plant_options"] == design._plant_options(shipped)
    for m in range(len(cs["kappa"])):
        assert uic.model_plant_options(cs, m)["z_weights"] == uic.DESIGN_Z_WEIGHTS
    with pytest.raises(SystemExit, match="not a grid point"):
        uic.main(base + ["--z-weight-at", "0.05,0:p=1"])
    with pytest.raises(SystemExit, match="K,G:NAME"):
        uic.main(base + ["--z-weight-at", "0,0"])
    with pytest.raises(SystemExit, match="delta-c-weight"):
        uic.main(base + ["--delta-c-weight", "-1"])


def _fake_part(parts, i: int, j: int, kappa: float, gamma: float, design: dict) -> None:
    """A part file as ``synthesize`` writes it, with 1-state placeholder matrices."""
    import json

    from cz150_marl.baselines.uic import controller_set
    from cz150_marl.baselines.uic.design import _resolve_plant_options

    ver = {"ok": True, "ok_level": True, "ok_stable": True, "ok_lower": True,
           "xi_method": "certificate", "xi_target": 2.0, "xi_analysis": 1.5, "rho_tail": 0.9,
           "rho_k": [0.9], "lower_bound": 1.0, "errors": []}
    meta = {"kappa": kappa, "gamma": gamma, "index": [i, j], "xi_min": 1.0, "xi": 1.3,
            "level_target": 1.3, "delta_cmd_trim": [0.0] * 4, "trim_state": [0.0] * 16,
            "course_offset": 0.0, "open_loop_rho": 1.0, "wall_s": 1.0, "verification": ver,
            "synthesis": {"relax": 1.3, "solver": "CLARABEL", "sdp1": {"wall_s": 1.0},
                          "sdp2": {"wall_s": 1.0}, "controller": {"wall_s": 1.0}},
            "plant_options": _resolve_plant_options(design, kappa, gamma),
            "design": design}
    z = np.zeros((6, 1, 1))
    np.savez(parts / controller_set._part_name(i, j), AK=z, BK=z, CK=z, DK=z, P=z,
             trim_state=np.zeros(16), delta_cmd_trim=np.zeros(4), kappa=np.array(kappa),
             gamma=np.array(gamma), xi_min=np.array(1.0), xi=np.array(1.3),
             level_target=np.array(1.3), meta_json=np.array(json.dumps(meta)))


def test_assemble_keeps_per_model_design_and_refuses_mixed_runs(tmp_path) -> None:
    """Per grid point weights end up in each model's ``plant_options`` (what ``verify`` and the
    tests rebuild); parts of two different synthesis runs are refused."""
    from cz150_marl.baselines import uic

    design = {"delta_c_weight": 5.0, "z_weights": {"p": 3.0, "dR": 2.0},
              "z_weights_at": {"0,0": {"p": 1.0}}}
    parts = tmp_path / "parts"
    parts.mkdir()
    _fake_part(parts, 2, 2, 0.0, 0.0, design)
    _fake_part(parts, 3, 2, 0.012, 0.0, design)
    out = uic.assemble(tmp_path)
    cs = uic.load_controller_set(out)
    assert cs["meta"]["plant_options"] == design
    by_point = {(float(cs["kappa"][m]), float(cs["gamma"][m])): uic.model_plant_options(cs, m)
                for m in range(2)}
    assert by_point[(0.0, 0.0)]["z_weights"] == {"p": 1.0, "dR": 2.0}
    assert by_point[(0.012, 0.0)]["z_weights"] == {"p": 3.0, "dR": 2.0}
    assert "z_weights_at" not in by_point[(0.0, 0.0)]
    _fake_part(parts, 4, 2, 0.02, 0.0, {**design, "delta_c_weight": 2.0})
    with pytest.raises(ValueError, match="different designs"):
        uic.assemble(tmp_path)


def test_plant_matches_nonlinear_step() -> None:
    """One ZOH step of the plant reproduces a small nonlinear RK4 step about the trim."""
    from cz150_marl.aircraft import AircraftParams
    from cz150_marl.physics import rk4_step

    p, info = build_plant(0.012, -0.11)
    params = AircraftParams()
    x0 = torch.tensor(info.trim_state, dtype=torch.float64)
    du = np.array([0.01, -0.01, 0.005, 2.0])
    u = torch.tensor(info.delta_cmd_trim + du, dtype=torch.float64)
    x1 = rk4_step(x0[None], u[None], params, 0.04)[0].numpy()
    # reference: trim motion over one step (psi advances, position moves along the trim path)
    xr = rk4_step(x0[None], torch.tensor(info.delta_cmd_trim)[None], params, 0.04)[0].numpy()
    dx = x1 - xr
    # position / heading error in the path frame at the reference's new heading
    c, s = math.cos(xr[8]), math.sin(xr[8])
    dx[0:2] = [c * dx[0] + s * dx[1], -s * dx[0] + c * dx[1]]
    pred = p.B2 @ du
    got = info.transform @ dx
    assert np.allclose(got, pred, rtol=0.05, atol=1e-4)


# ------------------------------------------------------------------------------------------------
# shipped controller set
# ------------------------------------------------------------------------------------------------
@needs_set
def test_shipped_set_covers_grid(cset: dict) -> None:
    assert len(cset["kappa"]) == 25 and cset["N"] == 5
    pairs = zip(cset["kappa"], cset["gamma"], strict=True)
    have = {(round(float(k), 6), round(float(g), 6)) for k, g in pairs}
    assert have == {(round(k, 6), round(g, 6)) for k in K_CON for g in GAMMA_CON}
    meta = cset["meta"]
    assert meta["complete"] and meta["all_verified"] and meta["dt"] == 0.04
    assert np.all(cset["xi"] <= 1.3 * cset["xi_min"] * (1 + 1e-6))


@pytest.mark.slow
@needs_set
def test_every_tail_closed_loop_is_stable(cset: dict, plants: dict) -> None:
    for m in range(len(cset["kappa"])):
        plant = plants[(float(cset["kappa"][m]), float(cset["gamma"][m]))]
        acl = closed_loop(plant, _ctrl(cset, m), cset["N"])[0]
        rho = np.max(np.abs(np.linalg.eigvals(acl)))
        assert rho < 1.0, (cset["kappa"][m], cset["gamma"][m], rho)


@needs_set
def test_stored_certificates_recheck_the_reported_level(cset: dict, plants: dict) -> None:
    """Floating-point re-check of every stored Lyapunov certificate on freshly built plants."""
    for m in range(len(cset["kappa"])):
        plant = plants[(float(cset["kappa"][m]), float(cset["gamma"][m]))]
        lvl, det = certificate_level(plant, _ctrl(cset, m))
        assert math.isfinite(lvl) and det["ok"]
        assert lvl <= cset["xi"][m] * (1 + 1e-6) + 1e-9
        assert lvl <= cset["level_target"][m] * (1 + 1e-6)


@needs_set
@pytest.mark.parametrize("kg", [(0.0, 0.0), (0.02, 0.21), (-0.012, -0.11)])
def test_lower_bound_below_reported_level(kg: tuple[float, float], cset: dict, plants: dict
                                          ) -> None:
    """Independent of any SDP: the truncated-operator lower bound stays below xi."""
    m = int(np.nonzero((np.isclose(cset["kappa"], kg[0])) & np.isclose(cset["gamma"], kg[1]))[0][0])
    ctrl = _ctrl(cset, m)
    lb = lower_bound(plants[kg], ctrl, horizon=250, iters=25)
    assert 0.5 * ctrl.xi < lb <= ctrl.xi * (1 + 1e-4)


# ------------------------------------------------------------------------------------------------
# synthesis from scratch on a reduced aircraft plant
# ------------------------------------------------------------------------------------------------
def _longitudinal(plant: Plant) -> Plant:
    st = [UIC_STATE_NAMES.index(n) for n in ("q", "u", "w", "theta", "h", "dE", "dT")]
    ys = [MEAS_NAMES.index(n) for n in ("q", "V_r", "theta", "h")]
    zs = [Z_NAMES.index(n) for n in ("q", "V_r", "theta", "h", "dE", "dT")]
    ds = [0, 2] + [3 + i for i in ys]  # wind N, D and the measured channels' noise
    us = [0, 3]
    lam = plant.Lam[st][:, [2, 3, 4]]
    return Plant(A=plant.A[np.ix_(st, st)], B1=plant.B1[np.ix_(st, ds)],
                 B2=plant.B2[np.ix_(st, us)], C1=plant.C1[np.ix_(zs, st)],
                 D11=plant.D11[np.ix_(zs, ds)], D12=plant.D12[np.ix_(zs, us)],
                 C2=plant.C2[np.ix_(ys, st)], D21=plant.D21[np.ix_(ys, ds)], Lam=lam)


@pytest.mark.slow
def test_reduced_aircraft_synthesis_from_scratch() -> None:
    plant = _longitudinal(build_plant(0.0, 0.11)[0])
    ctrl = synthesize(plant, N=2, relax=1.3, check=False)
    res = verify(plant, ctrl, analysis=False, horizon=200, iters=20)
    assert res["ok"], res
    assert res["xi_analysis"] <= 1.3 * ctrl.xi_min * (1 + 1e-6)
    assert res["lower_bound"] <= res["xi_analysis"]


# ------------------------------------------------------------------------------------------------
# policy mechanics
# ------------------------------------------------------------------------------------------------
def _toy_set(n_k: int = 2) -> dict:
    """A 2 x 2 grid of distinguishable scalar-ish controllers (nK = 2, N = 2)."""
    kap, gam, AK, BK, CK, DK = [], [], [], [], [], []
    for m, (k, g) in enumerate([(0.0, 0.0), (0.0, 0.1), (0.02, 0.0), (0.02, 0.1)]):
        kap.append(k)
        gam.append(g)
        AK.append(np.stack([0.5 * np.eye(n_k)] * 3))
        BK.append(np.stack([np.full((n_k, 10), 0.1 * (m + 1))] * 3))
        CK.append(np.stack([np.full((4, n_k), 1.0)] * 3))
        DK.append(np.stack([np.full((4, 10), float(i + 10 * m)) for i in range(3)]))
    return {"kappa": np.array(kap), "gamma": np.array(gam), "AK": np.stack(AK),
            "BK": np.stack(BK), "CK": np.stack(CK), "DK": np.stack(DK)}


def _ctx(kappa: list[float], gamma: list[float], t: list[int], te: torch.Tensor | None = None
         ) -> dict:
    b = len(kappa)
    return {"tracking_error": torch.ones(b, 13) if te is None else te,
            "kappa": torch.tensor(kappa), "gamma": torch.tensor(gamma),
            "t": torch.tensor(t), "cmd_ref": torch.zeros(b, 4)}


def test_policy_switching_time_index_and_state() -> None:
    half = (0.4, 0.4, 0.4, 60.0)
    pol = SwitchedUIC(_toy_set(), 2, half)
    te = torch.zeros(2, 13)
    te[:, 0] = 1.0  # dy = e_p
    ks = []
    for step in range(5):
        kap = [0.0, 0.0] if step < 3 else [0.019, 0.001]  # env 0 switches at step 3
        a = pol(None, _ctx(kap, [0.0, 0.04], [step, step], te))
        ks.append(pol.k.clone())
        u = a.double() * torch.tensor(half, dtype=torch.float64)
        # DK index = time index (toy) + 10 * model; CK xK adds the carried state
        assert torch.allclose(u[:, 0], pol.last_u[:, 0], rtol=1e-5)
    assert pol.model.tolist() == [2, 0]  # nearest grid points (0.02, 0.0) and (0.0, 0.0)
    assert [int(k[0]) for k in ks] == [1, 2, 2, 1, 2]  # restarted at the switch, clamped at N
    assert int(pol.n_switches[0]) == 1
    x_before = pol.xK.clone()
    assert torch.all(x_before != 0)
    pol.reset(torch.tensor([True, False]))
    assert torch.all(pol.xK[0] == 0) and torch.equal(pol.xK[1], x_before[1])
    assert int(pol.model[0]) == -1

    # controller state carried over vs reset at a switch
    outs = {}
    for reset_on_switch in (False, True):
        p = SwitchedUIC(_toy_set(), 1, half, reset_on_switch=reset_on_switch)
        for step in range(3):
            p(None, _ctx([0.0], [0.0], [step], te[:1]))
        outs[reset_on_switch] = p(None, _ctx([0.02], [0.0], [3], te[:1]))
    # first step after the switch: DK_0 of model 2 (= 20 per dy) plus CK xK (carried only)
    u_reset = float(outs[True][0, 0]) * 0.4
    u_carry = float(outs[False][0, 0]) * 0.4
    assert u_reset == pytest.approx(20.0, rel=1e-6)
    assert u_carry > u_reset


def test_policy_measurement_sign_of_height() -> None:
    te = torch.arange(13, dtype=torch.float64)[None]
    y = SwitchedUIC.measurement(te)
    assert y.shape == (1, 10) and float(y[0, 9]) == -9.0 and float(y[0, 8]) == 8.0


# ------------------------------------------------------------------------------------------------
# nonlinear closed-loop flights in the native env
# ------------------------------------------------------------------------------------------------
def _fly(config, condition: str, seeds: torch.Tensor, patterns: torch.Tensor | None = None
         ) -> tuple[dict[str, np.ndarray], float]:
    """Fly the shipped switched UIC through the evaluation trial runner; returns the per-trial
    metrics and the share of steps whose normalised action is beyond the half range (|a| > 1,
    where an RL policy's would be clipped)."""
    from cz150_marl.evaluation.trials import make_core, run_trials

    torch.set_num_threads(1)
    n = int(seeds.shape[0])
    pol = load_uic_policy(None, num_envs=n, config=config, device="cpu")
    clipped = []

    class Counting:
        uses_context = True
        clip_action = pol.clip_action  # the UIC is limited by the command limits only

        def reset(self, mask: torch.Tensor) -> None:
            pol.reset(mask)

        def __call__(self, obs: torch.Tensor, ctx: dict) -> torch.Tensor:
            a = pol(obs, ctx)
            clipped.append(float((a.abs() > 1).float().mean()))
            return a

    res = run_trials(make_core(config, condition), Counting(), seeds, patterns=patterns,
                     batch_size=n)
    return res, float(np.mean(clipped))


@pytest.mark.slow
@needs_set
def test_nominal_flights_follow_all_20_patterns() -> None:
    """No wind, turbulence, noise, delay, uncertainty or initial offset: MPE < 1 m everywhere."""
    from cz150_marl.envs.config import EnvConfig, InitialOffsetConfig
    from cz150_marl.evaluation.trials import trial_seeds

    cfg = EnvConfig.quiet(initial_offset=InitialOffsetConfig.zero())
    res, clip = _fly(cfg, "none", trial_seeds(20, 0), patterns=torch.arange(20))
    assert not res["failed"].any()
    assert np.all(res["steps"] == res["nominal_steps"])
    assert np.all(res["mpe"] < 1.0), res["mpe"]
    assert clip < 0.01


@pytest.mark.slow
@needs_set
def test_disturbed_stochastic_flights_complete() -> None:
    """Full disturbances (wind, Dryden, noise, delay, initial offset) and stochastic Delta_C
    (per-second rates, Delta_C_0 drawn): at most one of a sample of 20 trials ends early.
    (Over the evaluation's 1000 trials the shipped set fails 1.1 %; docs/learning.md,
    "Re-baseline".)"""
    from cz150_marl.envs.config import EnvConfig
    from cz150_marl.evaluation.trials import trial_seeds

    res, _ = _fly(EnvConfig(), "stochastic", trial_seeds(20, 1000))
    assert res["failed"].sum() <= 1, (res["steps"], res["maxpe"])
    assert np.all(np.isfinite(res["mpe"]))
