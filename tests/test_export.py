"""ONNX export: parity, closed-loop flight through ONNX Runtime, checkpoint errors.

A smoke run is trained once per module (``train.py experiment=smoke`` in a subprocess). The
deploy parts skip with a clear reason when the ``deploy`` extra (onnx, onnxruntime, onnxscript)
is absent; the checkpoint-error and normalisation tests need only the core install.
"""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from cz150_marl import export as E

ROOT = Path(__file__).resolve().parents[1]
DEPLOY_REASON = "the 'deploy' extra is not installed: pip install 'cz150-marl[deploy]'"
#: The smoke run observes what the quick recipe observes (the 30 default channels, then the
#: filtered errors, softsign-squashed), the air data and the path preview after them, so the
#: export is checked on the largest layout, with the envelope protection, the path
#: integrator, the integrating trim and the turn anticipation on (their laws go in the sidecar).
CHANNELS = ("V_r", "cross", "down")
RECIPE_OBS = ("env.integral_channels=[V_r,cross,down]", "env.integral_scale=[2.0,2.0,2.0]",
              "env.obs_squash=softsign", "env.air_data=true", "env.alpha_limiter=true",
              "env.speed_protection=true", "env.path_integrator=true", "env.path_preview=true",
              "env.auto_trim=true", "env.auto_trim_channels=[dA,dR]", "env.bank_limiter=true",
              "env.pitch_limiter=true", "env.wind_reference=full", "env.turn_lead=8.0",
              "env.turn_blend=16.0")


def _need_deploy() -> None:
    for name in ("onnx", "onnxruntime", "onnxscript"):
        pytest.importorskip(name, reason=DEPLOY_REASON)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("smoke_run")
    cmd = [sys.executable, "train.py", "experiment=smoke", f"hydra.run.dir={out}",
           "train.n_iter=1", "logging.tensorboard=false", "logging.progress=false",
           *RECIPE_OBS]
    env = dict(os.environ, OMP_NUM_THREADS="1")
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300, env=env)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-4000:]
    assert (out / "policies" / "aircraft.pt").is_file()
    assert (out / "checkpoints" / "last.pt").is_file()
    return out


@pytest.fixture(scope="module")
def exported(run_dir, tmp_path_factory):
    _need_deploy()
    out = tmp_path_factory.mktemp("export") / "policy.onnx"
    rc = E.main([str(run_dir), "--out", str(out), "--pwm", "--n-parity", "2048"])
    assert rc == 0
    return out


# ------------------------------------------------------------------- core install only
@pytest.mark.slow
def test_checkpoint_and_policy_file_give_the_same_policy(run_dir):
    a = E.load_run(run_dir)  # policies/aircraft.pt
    b = E.load_run(run_dir, "checkpoints/last.pt")
    assert a.checkpoint.name == "aircraft.pt" and b.checkpoint.name == "last.pt"
    x = torch.randn(16, a.aircraft.mean[0].in_features).clamp(-1, 1)
    with torch.no_grad():
        assert torch.equal(a.aircraft.mean(x), b.aircraft.mean(x))
    assert b.adversary is not None and a.config_hash == b.config_hash


def test_flight_module_reproduces_the_environment(run_dir):
    """In-graph normalisation == GameCore.observe; delta_cmd == GameCore.command before the
    envelope protection's floors (the flight computer applies those, from the sidecar)."""
    run = E.load_run(run_dir)
    core = E.make_core(run.cfg)
    module = E.FlightPolicy(run.aircraft, core, pwm=True)
    state = core.initial_state(torch.arange(8), torch.zeros(8, dtype=torch.long))
    for _ in range(5):
        obs = core.observe(state)
        raw = E.raw_observation(core, state, obs)
        assert torch.equal(module.normalise(raw), obs["aircraft"])
        with torch.no_grad():
            a, offset, cmd, pwm = module(raw)
            assert torch.equal(a, run.aircraft.mean(obs["aircraft"]))
        ref = obs["cmd_ref"].double()
        torch.testing.assert_close(cmd, core.command(state, a, protect=False).double(),
                                   atol=2e-5, rtol=0)
        torch.testing.assert_close(offset, cmd - ref, atol=1e-12, rtol=0)
        from cz150_marl.physics.actuators import command_to_pwm

        torch.testing.assert_close(pwm, command_to_pwm(cmd, run.cfg.aircraft), atol=1e-9,
                                   rtol=0)
        state, _ = core.step(state, a, torch.zeros(8, 6))


def test_corrupted_checkpoint_names_the_file(run_dir, tmp_path, capsys):
    bad = tmp_path / "corrupt.pt"
    bad.write_bytes((run_dir / "checkpoints" / "last.pt").read_bytes()[:1000])
    with pytest.raises(ValueError, match="corrupt.pt"):
        E.load_run(run_dir, bad)
    assert E.main([str(run_dir), "--checkpoint", str(bad), "--n-parity", "0"]) == 1
    err = capsys.readouterr().err
    assert str(bad) in err and "corrupted" in err
    missing = tmp_path / "nope.pt"
    with pytest.raises(ValueError, match="nope.pt"):
        E.load_run(run_dir, missing)


def test_mismatched_checkpoints_name_the_file(run_dir, tmp_path):
    # the adversary's policy instead of the aircraft's
    adv = run_dir / "policies" / "adversary.pt"
    with pytest.raises(ValueError, match=r"adversary\.pt.*'adversary' policy"):
        E.load_run(run_dir, adv)
    blob = torch.load(run_dir / "checkpoints" / "last.pt", weights_only=False)
    # weights of other network sizes
    wrong = dict(blob, actor={**blob["actor"], "aircraft": {
        k: v[..., :32] if v.dim() else v for k, v in blob["actor"]["aircraft"].items()}})
    path = tmp_path / "wrong_shapes.pt"
    torch.save(wrong, path)
    with pytest.raises(ValueError, match="wrong_shapes.pt.*do not match"):
        E.load_run(run_dir, path)
    # trained under another env configuration than the run's config.yaml
    cfg = json.loads(json.dumps(blob["config"]))
    cfg["env"]["action_half_range"] = [0.1, 0.1, 0.1, 10.0]
    path = tmp_path / "other_env.pt"
    torch.save(dict(blob, config=cfg), path)
    with pytest.raises(ValueError, match="other_env.pt.*env.action_half_range"):
        E.load_run(run_dir, path)
    # written before a config field existed (here two that sit at their defaults): read with
    # the defaults, as config.yaml is, so it matches
    cfg = json.loads(json.dumps(blob["config"]))
    del cfg["env"]["integral_mode"], cfg["env"]["disturbances"]["air_data_std"]
    path = tmp_path / "older_schema.pt"
    torch.save(dict(blob, config=cfg), path)
    assert E.load_run(run_dir, path).checkpoint == path
    # not a checkpoint at all
    path = tmp_path / "list.pt"
    torch.save([1, 2, 3], path)
    with pytest.raises(ValueError, match="list.pt"):
        E.load_run(run_dir, path)


def test_missing_deploy_extra_says_which_extra(monkeypatch, run_dir, capsys):
    monkeypatch.setitem(sys.modules, "onnxruntime", None)
    with pytest.raises(ImportError, match=r"pip install 'cz150-marl\[deploy\]'"):
        E.require_deploy()
    assert E.main([str(run_dir), "--n-parity", "0"]) == 3
    assert "cz150-marl[deploy]" in capsys.readouterr().err


# ----------------------------------------------------------------------- deploy parts
@pytest.mark.slow
def test_export_parity_and_sidecar(exported, run_dir):
    side = json.loads(exported.with_suffix(".json").read_text())
    par = side["parity"]
    assert par["n"] == 2048 and par["tol"] == 1e-5
    for key in ("onnx_vs_torch/action", "onnx_vs_torch/delta_cmd_offset",
                "onnx_vs_torch/delta_cmd", "onnx_vs_torch/pwm", "onnx_vs_policy/action",
                "normalise_vs_env/observation", "pwm_vs_bisection/pwm"):
        assert par[key] <= 1e-5, (key, par[key])
    names = [c["name"] for c in side["input"]["channels"]]
    from cz150_marl.envs.channels import aircraft_obs_names

    assert names == list(aircraft_obs_names("ground_velocity", CHANNELS, air_data=True,
                                            path_preview=True))
    assert names[-8:] == ["int_V_r", "int_cross", "int_down", "alpha", "beta", "next_kappa",
                          "next_gamma", "to_next"]
    assert [c["scale"] for c in side["input"]["channels"][-8:]] == pytest.approx(
        [2.0, 2.0, 2.0, 0.35, 0.35, 0.02, 0.21, 100.0])
    assert [c["unit"] for c in side["input"]["channels"][-5:]] == ["rad", "rad", "1/m", "rad",
                                                                  "m"]
    assert side["error_filter"]["channels"] == list(CHANNELS)
    assert side["error_filter"]["tau_s"] == 5.0 and side["input"]["obs_squash"] == "softsign"
    assert side["error_filter"]["mode"] == "filter"
    assert side["error_filter"]["update"].startswith("m_(k+1) = m_k + dt / tau_s")
    assert [o["name"] for o in side["outputs"]] == ["action", "delta_cmd_offset", "delta_cmd",
                                                   "pwm"]
    prot = side["envelope_protection"]
    assert prot["alpha_limiter"]["alpha_limit_deg"] == 12.0
    assert prot["speed_protection"]["protect_airspeed_m_s"] == 12.0
    assert "delta_E_ref - half_range_E" in prot["alpha_limiter"]["law"]
    assert prot["bank_limiter"]["bank_limit_deg"] == 60.0
    assert "centre" not in prot["bank_limiter"]  # about delta_A_ref (bank_limit_trimmed off)
    assert prot["pitch_limiter"]["pitch_limit_deg"] == 40.0
    assert "attitude_lead" not in prot  # the run's limiters have no lead
    integ = side["path_integrator"]
    assert integ["gain_per_s"] == 0.05 and integ["limit_m"] == 10.0 and integ["dt_s"] == 0.04
    assert "path integrator" in side["input"]["channels"][8]["description"]
    wind = side["wind_reference"]
    assert "chi_g" in wind["law"] and wind["g_m_s2"] == pytest.approx(9.81)
    assert "ground course error" in side["input"]["channels"][6]["description"]
    assert "wind-corrected" in side["input"]["channels"][4]["description"]
    assert side["turn_lead"]["lead_m"] == 8.0 and "s_k + lead_m" in side["turn_lead"]["applied"]
    assert side["turn_lead"]["blend_m"] == 16.0 and "blend_m" in side["turn_lead"]["applied"]
    trim = side["auto_trim"]
    assert trim["channels"] == ["dA", "dR"] and trim["tau_s"] == 5.0
    assert set(trim["limit"]) == {"dA", "dR"} and "b_(k+1)" in trim["law"]
    assert side["dt"] == 0.04 and len(side["trim_table"]["trims"]) == 21
    assert side["source"]["config_hash"] == E.load_run(run_dir).config_hash
    assert side["flight_computer"]["overrides"] == {}  # the run's own settings
    assert side["versions"]["onnxruntime"] and side["versions"]["torch"] == torch.__version__


def test_parity_failure_is_loud(exported, run_dir):
    run = E.load_run(run_dir)
    core = E.make_core(run.cfg)
    raw, env_obs, _ = E.collect_observations(run, 256)
    net = E.load_run(run_dir).aircraft
    with torch.no_grad():
        net.mean[-1].bias.add_(1e-3)  # the PyTorch side no longer matches the ONNX file
    module = E.FlightPolicy(net, core, pwm=True)
    with pytest.raises(E.ParityError, match="parity check FAILED.*onnx_vs_torch/action"):
        E.parity_check(exported, module, net, raw, env_obs)


def test_fly_onnx_matches_torch(exported, capsys):
    spec = importlib.util.spec_from_file_location("fly_onnx", ROOT / "examples" / "fly_onnx.py")
    fly = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(fly)
    res = fly.main([str(exported), "--seed", "3", "--max-steps", "120", "--compare-torch"])
    out = capsys.readouterr().out
    assert "MPE" in out and "MaxPE" in out
    onnx, ref = res["onnx"], res["torch"]
    assert onnx["steps"] == ref["steps"] > 0
    assert abs(onnx["mpe"] - ref["mpe"]) < 1e-3
    assert abs(onnx["maxpe"] - ref["maxpe"]) < 1e-3


def test_export_without_pwm_with_flight_computer_overrides(run_dir, tmp_path, capsys):
    """A plain export, flown with other flight-computer settings than the run's: the graph is
    the same, the sidecar describes the settings as exported (and where they came from), and
    the standalone runner flies them."""
    _need_deploy()
    import onnx

    out = tmp_path / "plain.onnx"
    fc = E.flight_computer_overrides(["turn_lead=4", "env.bank_limit_deg=65",
                                      "bank_limit_gain=1.5", "alpha_limiter=false",
                                      "attitude_lead=0.3"])
    res = E.export(run_dir, out=out, pwm=False, n_parity=256, verbose=False,
                   flight_computer=fc)
    model = onnx.load(str(out))
    assert [o.name for o in model.graph.output] == ["action", "delta_cmd_offset", "delta_cmd"]
    assert res["parity"]["onnx_vs_torch/delta_cmd"] <= 1e-5
    side = json.loads(out.with_suffix(".json").read_text())
    assert side["flight_computer"]["overrides"] == {"turn_lead": 4.0, "bank_limit_deg": 65.0,
                                                    "bank_limit_gain": 1.5,
                                                    "alpha_limiter": False,
                                                    "attitude_lead": 0.3}
    assert side["flight_computer"]["trained"] == {"turn_lead": 8.0, "bank_limit_deg": 60.0,
                                                  "bank_limit_gain": 2.0,
                                                  "alpha_limiter": True, "attitude_lead": 0.0}
    assert side["turn_lead"]["lead_m"] == 4.0
    prot = side["envelope_protection"]
    assert "alpha_limiter" not in prot and "speed_protection" in prot
    assert prot["bank_limiter"]["bank_limit_deg"] == 65.0
    assert prot["bank_limiter"]["gain_rad_per_rad"] == 1.5
    assert prot["attitude_lead"]["lead_s"] == 0.3  # the limiters' lead, flown, not trained
    # the weights' run is still named by its trained config
    assert side["source"]["config_hash"] == E.load_run(run_dir).config_hash
    spec = importlib.util.spec_from_file_location("fly_onnx", ROOT / "examples" / "fly_onnx.py")
    fly = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(fly)
    flown = fly.main([str(out), "--seed", "3", "--max-steps", "60", "--compare-torch"])
    capsys.readouterr()
    assert abs(flown["onnx"]["mpe"] - flown["torch"]["mpe"]) < 1e-3


def test_export_warns_without_the_flight_computer_a_run_records(run_dir, tmp_path):
    """A run whose train.flight_computer names a flight computer (the robust recipe's stage
    3) warns when exported without it, and not with --flight-computer <it>."""
    _need_deploy()
    import shutil
    import warnings

    run = tmp_path / "meant"
    shutil.copytree(run_dir, run, ignore=shutil.ignore_patterns("export"))
    text = (run / "config.yaml").read_text()
    assert "flight_computer: ''" in text
    (run / "config.yaml").write_text(text.replace("flight_computer: ''",
                                                  "flight_computer: recommended"))
    with pytest.warns(UserWarning, match="--flight-computer recommended"):
        E.export(run, out=tmp_path / "a.onnx", n_parity=0, verbose=False)
    with warnings.catch_warnings():
        warnings.filterwarnings("error", message=".*train.flight_computer.*")
        E.export(run, out=tmp_path / "b.onnx", n_parity=0, verbose=False,
                 flight_computer=E.flight_computer_overrides(["recommended"]))


def test_flight_computer_overrides_are_checked():
    assert E.flight_computer_overrides(["auto_trim_channels=[dA,dR]", "pitch_limiter=true",
                                        "turn_lead=8"]) == {
        "auto_trim_channels": ["dA", "dR"], "pitch_limiter": True, "turn_lead": 8}
    for items, match in ((["observation=paper"], "not a flight-computer setting"),
                         (["action_half_range=[1,1,1,1]"], "not a flight-computer setting"),
                         (["turn_lead"], "expected KEY=VALUE"),
                         (["turn_lead="], "expected KEY=VALUE"),
                         (["turn_lead=4", "env.turn_lead=6"], "given twice")):
        with pytest.raises(ValueError, match=match):
            E.flight_computer_overrides(items)
    from cz150_marl.envs.config import flight_computer_settings

    named = E.flight_computer_overrides(["recommended", "turn_lead=10"])
    assert named == {**flight_computer_settings("recommended"), "turn_lead": 10}
    for items, match in ((["recommended", "recommended"], "one named flight computer"),
                         (["bogus"], "named flight computer, one of")):
        with pytest.raises(ValueError, match=match):
            E.flight_computer_overrides(items)
    from cz150_marl.training.config import RunConfig

    with pytest.raises(ValueError, match="turn_lead"):
        E.with_flight_computer(RunConfig(), {"turn_lead": -1.0})
    cfg = E.with_flight_computer(RunConfig(), {"auto_trim_channels": ["dA"], "auto_trim": True})
    assert cfg.env.auto_trim_channels == ("dA",) and cfg.env.auto_trim


def test_cli_exit_codes(monkeypatch, capsys):
    def fail(*args, **kwargs):
        raise E.ParityError("parity check FAILED for x.onnx")

    monkeypatch.setattr(E, "export", fail)
    assert E.main(["somewhere"]) == 2
    assert "parity check FAILED" in capsys.readouterr().err
    monkeypatch.undo()
    assert E.main(["/nonexistent/run", "--n-parity", "0"]) in (1, 3)
    capsys.readouterr()
    assert E.main(["somewhere", "--flight-computer", "observation=paper"]) == 1
    assert "not a flight-computer setting" in capsys.readouterr().err
