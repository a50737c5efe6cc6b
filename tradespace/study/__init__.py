"""The study layer: the parameter registry, study files and their jobs, sampled designs
and the Gaussian-process surrogate. It knows the model's reference values and nothing
of the optimal-control solver, the store, the pipeline or the reports.

- :mod:`~tradespace.study.parameters`: the one registry of study parameters;
- :mod:`~tradespace.study.studyfile`: reading and validating study files (TOML);
- :mod:`~tradespace.study.jobs`: a study's jobs, their keys and warm-start neighbours;
- :mod:`~tradespace.study.design`: sampled designs (the ``[design]`` section);
- :mod:`~tradespace.study.surrogate`: the Gaussian process of refine and the indices.
"""

from .jobs import (
    DESIGN_DIM,
    KEY_LENGTH,
    MODEL_VERSION,
    WARM_INCOMPATIBLE_AXES,
    GridNeighbours,
    Job,
    Study,
    canonical_json,
    expand_grid,
    job_axis_values,
    job_key,
)
from .parameters import (
    JOB_PARAMS,
    KEY_PARAMS,
    MODES,
    OBJECTIVES,
    PARAMS,
    SECTIONS,
    TARGETS,
    Param,
    job_params,
)
from .studyfile import (
    MAX_JOBS,
    TOP_LEVEL,
    StudyError,
    StudySyntaxError,
    design_lines,
    load_study,
    loads_study,
    parse_study,
    study_summary,
)

__all__ = [
    "DESIGN_DIM", "JOB_PARAMS", "KEY_LENGTH", "KEY_PARAMS", "MAX_JOBS", "MODEL_VERSION",
    "MODES", "OBJECTIVES", "PARAMS", "SECTIONS", "TARGETS", "TOP_LEVEL",
    "WARM_INCOMPATIBLE_AXES", "GridNeighbours", "Job", "Param", "Study", "StudyError",
    "StudySyntaxError", "canonical_json", "design_lines", "expand_grid", "job_axis_values",
    "job_key", "job_params", "load_study", "loads_study", "parse_study", "study_summary",
]
