"""Evaluation of trained controllers and baselines (paper IV).

The metrics are defined in docs/modelling.md, "Evaluation metrics".

Modules, in pipeline order: :mod:`~cz150_marl.evaluation.config` (typed config of
``evaluate.py``), :mod:`~cz150_marl.evaluation.policies` (controllers from run dirs, baselines),
:mod:`~cz150_marl.evaluation.adversary` (the evaluation adversary trained against UIC),
:mod:`~cz150_marl.evaluation.trials` (batched trials with common random numbers),
:mod:`~cz150_marl.evaluation.metrics` (per-trial MPE, MaxPE, effort, saturation, failure),
:mod:`~cz150_marl.evaluation.tables` and :mod:`~cz150_marl.evaluation.figures` (outputs),
:mod:`~cz150_marl.evaluation.pipeline` (all of it, as run by ``evaluate.py``).
"""
