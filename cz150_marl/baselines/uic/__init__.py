"""Switched UIC baseline: synthesis CLI, the shipped controller set and the batched policy.

One responsibility per module (docs/uic.md, "Plants, synthesis, shipped set, policy"):

- :mod:`.systems`: plant and controller containers, coordinate scalings, the closed loop;
- :mod:`.plants`: the 25 linearised aircraft plants of K_con x Gamma_con;
- :mod:`.lmi`: LMI / SDP helpers (symmetrised cvxpy blocks, the solver call);
- :mod:`.synthesis`: the SDP synthesis of one N-eventually time-invariant controller;
- :mod:`.certification`: certificate re-check, analysis SDP, lower bound, verification;
- :mod:`.design`: the shipped design (``DESIGN_*``) and the design stored with a set;
- :mod:`.controller_set`: the controller set on disk (load, part files, assemble);
- :mod:`.policy`: the switched controller as a batched aircraft policy (:func:`load_uic_policy`);
- :mod:`.cli`: ``python -m cz150_marl.baselines.uic synthesize | assemble | verify``.

The names below need no SDP solver; :mod:`.synthesis` and :mod:`.certification` need the ``uic``
extra (cvxpy, Clarabel) and are imported from their modules.
"""

from cz150_marl.baselines.uic.cli import main
from cz150_marl.baselines.uic.controller_set import (
    DATA_DIR,
    DEFAULT_SET,
    assemble,
    load_controller_set,
)
from cz150_marl.baselines.uic.design import (
    DESIGN_DELTA_C_WEIGHT,
    DESIGN_NOISE_FACTORS,
    DESIGN_Z_WEIGHTS,
    model_plant_options,
)
from cz150_marl.baselines.uic.policy import SwitchedUIC, load_uic_policy

__all__ = [
    "DATA_DIR",
    "DESIGN_DELTA_C_WEIGHT",
    "DESIGN_NOISE_FACTORS",
    "DESIGN_Z_WEIGHTS",
    "DEFAULT_SET",
    "SwitchedUIC",
    "assemble",
    "load_controller_set",
    "load_uic_policy",
    "main",
    "model_plant_options",
]
