"""mrldm for SUMO: see docs/SUMO.md and ``python -m mrldm_sumo --help``."""
