# CZ-150 (E-flite Carbon-Z Cessna 150T): paper appendix, Tables V-VII, plus this project's
# settings (docs/modelling.md, Aircraft model). Every value is a default of
# cz150_marl.aircraft.AircraftParams (units in its docstrings), stored by
# cz150_marl.config_store as aircraft/base; `python train.py --cfg job` prints them all.
defaults:
  - base
  - _self_
