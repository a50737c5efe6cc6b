"""Reference values of the model: the paper's Table 2 vehicle, the max-L/D bands, the
solver defaults, and the names of the solve modes and objectives.

This module imports nothing. The model and optimal-control layers take their defaults
from here, and the study-file registry (:mod:`tradespace.study.parameters`) reads its
defaults from here too, so a default is written once and the physics never depends on
the study layer. ``docs/model.md`` §2 explains the values.
"""

# --- the reference vehicle (Brown & Chou, Table 2) ------------------------------------

#: Number of aeroshell arms N.
N_ARMS = 8
#: Arm length L [m].
ARM_LENGTH_M = 4.52
#: Nose (stagnation-point) radius r_n [m].
NOSE_RADIUS_M = 0.5
#: Entry mass m [kg].
MASS_KG = 1250.0

# --- solve modes and objectives (docs/model.md §6) -------------------------------------

#: Solve modes: controls banded around the max-L/D shape, the whole control box, or the
#: arms fixed at the max-L/D shape (a rigid shell) with α and σ in the whole box.
MODES = ("max_ld", "free", "rigid")
#: The default solve mode (the paper's reported runs).
MODE = "max_ld"
#: Costs the optimal-control problem can minimise.
OBJECTIVES = ("interface", "interface_sum", "mission", "gross_mass")
#: The default cost: problem (28)'s ΔV_deorbit² + ΔV_recirc² at the interface.
OBJECTIVE = "interface"

# --- the max-L/D bands (paper §III.F.3) ------------------------------------------------

#: Half-width of the arm band around the max-L/D shape [deg].
ARM_BAND_DEG = 2.0
#: Centre and half-width of the angle-of-attack band [deg].
ALPHA_CENTER_DEG = 9.0
ALPHA_BAND_DEG = 1.0
#: Centre and half-width of the bank-angle band [deg].
BANK_CENTER_DEG = 90.0
BANK_BAND_DEG = 30.0

# --- solver defaults (docs/model.md §6) ------------------------------------------------

#: Multiple-shooting intervals.
N_INTERVALS = 50
#: IPOPT iteration limit.
MAX_ITER = 1000
#: Per-solve wall-time limit [s].
MAX_WALL_S = 120.0
