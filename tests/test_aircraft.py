"""Aircraft parameters: the dataclass defaults, the composed Hydra config and the paper agree.

:class:`AircraftParams` holds every number once; ``conf/aircraft/cz150.yaml`` extends the Hydra
node built from its defaults (:mod:`cz150_marl.config_store`). These tests check that composing
``conf/`` gives exactly the defaults, that the defaults equal the paper's appendix (Tables V-VII
and the Delta_C / nu_C bounds, transcribed here by hand from ``paper/000_119b767c4009d5ff.txt``),
and that malformed configs are rejected.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest

from cz150_marl.aircraft import (
    ActuatorParams,
    AeroCoefficients,
    AircraftParams,
    UncertaintyBounds,
    aircraft_from_dict,
    load_aircraft,
)

YAML_PATH = Path(__file__).resolve().parents[1] / "conf" / "aircraft" / "cz150.yaml"


def _defaults_dict() -> dict:
    """The defaults as a plain dict (what the composed ``aircraft`` group holds)."""
    from cz150_marl.config_store import config_nodes

    return next(node for group, _, node in config_nodes() if group == "aircraft")


def _diff(a, b, prefix: str = "aircraft") -> list[str]:
    """Field-by-field differences between two (nested) dataclass instances."""
    out = []
    for f in dataclasses.fields(a):
        va, vb = getattr(a, f.name), getattr(b, f.name)
        if dataclasses.is_dataclass(va):
            out += _diff(va, vb, f"{prefix}.{f.name}")
        elif va != vb or type(va) is not type(vb):
            out.append(f"{prefix}.{f.name}: {va!r} != {vb!r}")
    return out


# ---------------------------------------------------------------------------------------------
# composed Hydra config <-> dataclass
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("config_name", ["config", "evaluate"])
def test_composed_aircraft_is_exactly_the_defaults(compose_conf, config_name):
    data = compose_conf(config_name)["aircraft"]
    nested = {"aero": AeroCoefficients, "actuators": ActuatorParams,
              "uncertainty": UncertaintyBounds}
    # every field spelled out (nothing left to a silent fallback)
    assert set(data) == {f.name for f in dataclasses.fields(AircraftParams)}
    for key, cls in nested.items():
        assert set(data[key]) == {f.name for f in dataclasses.fields(cls)}, key
    loaded, defaults = aircraft_from_dict(data), AircraftParams()
    assert _diff(loaded, defaults) == []
    assert loaded == defaults
    # Equal objects must hash alike: trims are cached on the params object.
    assert hash(loaded) == hash(defaults)


def test_aircraft_override_changes_only_its_key(compose_conf):
    data = compose_conf("config", "aircraft.mass=5.5", "aircraft.aero.cm_0=0.05")["aircraft"]
    assert _diff(aircraft_from_dict(data), AircraftParams(mass=5.5).replace(
        aero=dataclasses.replace(AeroCoefficients(), cm_0=0.05))) == []
    assert len(_diff(aircraft_from_dict(data), AircraftParams())) == 2


@pytest.mark.parametrize("path", [None, YAML_PATH, str(YAML_PATH)])
def test_load_aircraft_equals_defaults_field_by_field(path):
    loaded = load_aircraft(path)
    defaults = AircraftParams()
    assert _diff(loaded, defaults) == []
    assert loaded == defaults
    assert hash(loaded) == hash(defaults)


def test_load_aircraft_rejects_a_defaults_list_it_cannot_follow(tmp_path):
    path = tmp_path / "other.yaml"
    path.write_text("defaults:\n  - cz150\n  - _self_\nmass: 5.0\n")
    with pytest.raises(ValueError, match="Hydra"):
        load_aircraft(path)


def test_loaded_sequences_are_float_tuples(compose_conf):
    loaded = aircraft_from_dict(compose_conf("config")["aircraft"])
    for coeffs in loaded.actuators.pwm_coeffs:
        assert isinstance(coeffs, tuple) and all(isinstance(c, float) for c in coeffs)
    for lim in loaded.actuators.pwm_limits:
        assert isinstance(lim, tuple) and len(lim) == 2 and lim[0] < lim[1]
    assert isinstance(loaded.uncertainty.delta_min, tuple)


# ---------------------------------------------------------------------------------------------
# dataclass <-> paper (hand transcription of the appendix tables)
# ---------------------------------------------------------------------------------------------

PAPER_TABLE_V = {
    "mass": 4.90, "cbar": 0.320, "span": 2.12, "area": 0.680, "d_prop": 0.406,
    "jxx": 0.546, "jyy": 0.430, "jzz": 0.801, "jxz": 0.066,
}

PAPER_TABLE_VI = {
    "cx_alpha2": 3.82, "cx_j": 0.111, "cx_j2": 0.0575, "cx_de_alpha": 1.08, "cx_0": -0.00680,
    "cy_beta": -0.613, "cy_p": -0.136, "cy_r": -0.284, "cy_da": -0.131, "cy_dr": 0.0481,
    "cy_0": 0.0214,
    "cz_alpha": -4.925, "cz_q": 16.9, "cz_de": -0.161, "cz_0": 0.0296,
    "cl_beta": -0.0530, "cl_p": -0.215, "cl_r": 0.0326, "cl_da": -0.0758, "cl_0": -0.0002,
    "cm_alpha": -0.356, "cm_alpha3": 1.85, "cm_q": -1.59, "cm_de": -0.197, "cm_q_de": 9.71,
    "cm_0": 0.0340,
    "cn_beta": 0.0390, "cn_p": 0.00470, "cn_r": -0.0991, "cn_da": 0.0150, "cn_dr": -0.0259,
    "cn_0": 0.00004,
}


def test_physical_properties_match_paper_table_v():
    p = AircraftParams()
    for name, value in PAPER_TABLE_V.items():
        assert getattr(p, name) == value, name
    assert p.g == 9.81
    # Additions of docs/modelling.md: J0 = 2, ISA at H0 = 630 m, variable density by default.
    assert p.j0 == 2.0 and p.field_elevation == 630.0 and p.rho_sl == 1.225
    assert p.constant_density is False


def test_aero_coefficients_match_paper_table_vi():
    a = AircraftParams().aero
    assert {f.name for f in dataclasses.fields(a)} == set(PAPER_TABLE_VI)
    for name, value in PAPER_TABLE_VI.items():
        assert getattr(a, name) == value, name


def test_actuators_match_paper_table_vii():
    act = AircraftParams().actuators
    # Table VII lists c3, c2, c1, c0 per channel; the dataclass stores [c0, c1, c2, c3].
    assert act.pwm_coeffs_elevator == (-8.87e-1, 7.21e-2, -9.54e-6, -8.24e-8)
    assert act.pwm_coeffs_aileron == (-2.56e-1, -6.24e-2, 1.08e-8, -3.98e-8)
    assert act.pwm_coeffs_rudder == (-7.40e-1, 1.16e-1, 7.58e-6, -2.72e-7)
    assert act.pwm_coeffs_throttle == (2.91e3, 6.56e3)
    # tau_A = 0.083, tau_E = 0.071, tau_R = 0.071, tau_T = 0.082 s; property order is E, A, R, T.
    assert act.tau == (0.071, 0.083, 0.071, 0.082)
    # PWM limits of docs/modelling.md (authors' servo ranges, centred).
    assert act.pwm_limits == ((-400.0, 400.0), (-400.0, 400.0), (-300.0, 300.0), (0.0, 1.0))


def test_uncertainty_bounds_match_paper():
    u = AircraftParams().uncertainty
    assert u.delta_max == (0.0258, 0.0510, 0.0872, 0.0204, 0.0330, 0.0084)
    assert u.delta_min == tuple(-v for v in u.delta_max)
    assert u.rate_min == (-0.0180, -0.0289, -0.0598, -0.0128, -0.0299, -0.0044)
    assert u.rate_max == (0.0175, 0.0287, 0.0606, 0.0128, 0.0299, 0.0044)


# ---------------------------------------------------------------------------------------------
# malformed configs
# ---------------------------------------------------------------------------------------------


def test_unknown_top_level_key_raises_naming_it():
    data = _defaults_dict()
    data["wing_loading"] = 7.2
    with pytest.raises(ValueError, match="wing_loading"):
        aircraft_from_dict(data)


@pytest.mark.parametrize("section", ["aero", "actuators", "uncertainty"])
def test_unknown_nested_key_raises_naming_key_and_section(section):
    data = _defaults_dict()
    data[section] = dict(data[section], bogus_coefficient=1.0)
    with pytest.raises(ValueError) as err:
        aircraft_from_dict(data)
    msg = str(err.value)
    assert "bogus_coefficient" in msg
    assert section in msg


def test_unknown_key_in_yaml_file_raises(tmp_path):
    text = YAML_PATH.read_text() + "\nmotor_kv: 900\n"
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ValueError, match="motor_kv"):
        load_aircraft(path)


def test_partial_dict_falls_back_to_defaults():
    p = aircraft_from_dict({"mass": 5.5, "aero": {"cm_0": 0.05}})
    assert p.mass == 5.5 and p.aero.cm_0 == 0.05
    assert p.aero.cm_alpha == AeroCoefficients().cm_alpha
    assert p.span == AircraftParams().span


@pytest.mark.parametrize(
    "changes",
    [
        {"mass": -4.9},
        {"mass": 0.0},
        {"mass": math.nan},
        {"span": -2.12},
        {"jyy": 0.0},
        {"g": math.inf},
        # Jxx Jzz - Jxz^2 = 0.546 * 0.801 - 0.7^2 < 0: not positive definite.
        {"jxz": 0.7},
    ],
)
def test_invalid_values_raise(changes):
    with pytest.raises(ValueError):
        AircraftParams(**changes)
    with pytest.raises(ValueError):
        aircraft_from_dict(changes)
    with pytest.raises(ValueError):
        AircraftParams().replace(**changes)


def test_negative_mass_message_names_field():
    with pytest.raises(ValueError, match="mass"):
        aircraft_from_dict({"mass": -1.0})


@pytest.mark.parametrize(
    "changes",
    [
        {"delta_min": (-0.1,) * 5},  # wrong length
        {"delta_max": (0.1, 0.1, 0.1, 0.1, 0.1, -0.01)},  # box must contain 0
        {"rate_min": (0.01,) * 6},  # rate box must contain 0
    ],
)
def test_invalid_uncertainty_bounds_raise(changes):
    with pytest.raises(ValueError):
        UncertaintyBounds(**changes)
    with pytest.raises(ValueError):
        aircraft_from_dict({"uncertainty": {k: list(v) for k, v in changes.items()}})


def test_params_are_frozen_and_replace_copies():
    p = AircraftParams()
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.mass = 1.0  # type: ignore[misc]
    q = p.replace(j0=0.0)
    assert q.j0 == 0.0 and p.j0 == 2.0 and q.aero == p.aero


def test_uncertainty_bounds_scaled_multiplies_the_amplitude_box_only():
    b = UncertaintyBounds()
    s = b.scaled(1.5)
    assert s.delta_min == pytest.approx([1.5 * v for v in b.delta_min])
    assert s.delta_max == pytest.approx([1.5 * v for v in b.delta_max])
    assert (s.rate_min, s.rate_max, s.rate_per, s.initial) == (
        b.rate_min, b.rate_max, b.rate_per, b.initial)
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="amplitude scale"):
            b.scaled(bad)
