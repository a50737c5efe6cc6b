"""The Betts benchmarks (docs/validation.md §B, §C): the shuttle maximum crossrange
with and without its heating limit and the aeroassisted plane change, flown through
our own equations of motion and transcription, and the ``tradespace validate``
command that compares them with the published optima.

- :mod:`~tradespace.betts.vehicles`: drag polars, Betts' planets and units;
- :mod:`~tradespace.betts.problems`: the cases as OCPSpecs, bounds, guesses,
  :func:`~tradespace.betts.problems.solve_betts`;
- :mod:`~tradespace.betts.validate`: :func:`~tradespace.betts.validate.run_validation`,
  the table and the CLI command.

(Not to be confused with :mod:`tradespace.model.validation`, the input checks.)
"""
