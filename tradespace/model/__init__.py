"""The model layer: physics and reference values, free of I/O and of every layer above.

- :mod:`~tradespace.model.reference`: the paper's Table 2 vehicle, the max-L/D bands,
  solver defaults, solve modes and objectives (imports nothing);
- :mod:`~tradespace.model.constants`: the planet and physical constants;
- :mod:`~tradespace.model.vehicle`: the interface every vehicle model implements;
- :mod:`~tradespace.model.aero`: the N-arm faceted shell, Newtonian panels (eqs. 1–7);
- :mod:`~tradespace.model.dynamics`: the equations of motion (eqs. 8–16);
- :mod:`~tradespace.model.orbit`: frames, inclination and ΔV budgets (eqs. 17–27);
- :mod:`~tradespace.model.heating`: heat rate, loads and the Table 3 metrics;
- :mod:`~tradespace.model.sizing`: the entry-mass model of a sized vehicle;
- :mod:`~tradespace.model.backend`: the numpy/CasADi operations the physics is
  written with; :mod:`~tradespace.model.validation`: input checks.
"""
