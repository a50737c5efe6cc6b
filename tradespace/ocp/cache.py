"""Built transcriptions of problem (28), kept per vehicle family.

Building the NLP (the SX graph, then each IPOPT set-up on first use) costs seconds;
solving a built one costs tenths. A :class:`BuildCache` holds the built
:class:`~tradespace.ocp.transcription.MultipleShooting` objects keyed by everything
that changes the NLP's structure: the vehicle's non-parametric fields (its
*family*: type and, for the aeroshell, the arm count and aerodynamic options), the
planet, the discretisation, which limits exist, the smoothing, the IPOPT options
and the objective. Mass and geometry are NLP parameters and do not enter the key.

``build_s`` is the total time spent building NLPs through the cache, including
IPOPT set-ups built lazily after an entry was stored; the difference of two reads
is the build time paid in between (0 when a cached NLP served it).

A process keeps one cache per thread at most: CasADi objects are not shared across
threads or processes.
"""

from __future__ import annotations

import dataclasses
import warnings

from ..model.constants import EARTH, PARKING_ALT_M, Planet
from . import codegen
from .skip import skip_entry_spec, vehicle_params
from .stagewise import NLP_SOLVERS, StagewiseShooting
from .transcription import MultipleShooting

#: key under which a BuildCache is kept inside a plain dict passed as ``cache``
DICT_KEY = "tradespace.ocp.BuildCache"


def vehicle_key(vehicle) -> tuple:
    """Everything about a vehicle that is *not* an NLP parameter (its family)."""
    params = set(vehicle_params(vehicle))
    if dataclasses.is_dataclass(vehicle):
        items = tuple(
            (f.name, getattr(vehicle, f.name)) for f in dataclasses.fields(vehicle)
            if f.name not in params
        )
    else:  # pragma: no cover - any other Vehicle implementation
        items = (id(vehicle),)
    return (type(vehicle).__name__, items)


def transcription_key(
    vehicle, planet: Planet = EARTH, n_intervals: int = 50, substeps: int = 1,
    limits: tuple[str, ...] = (), smoothing: float = 1e-6, ipopt_options: dict | None = None,
    objective: str = "interface", parking_alt_m: float = PARKING_ALT_M,
    compiled: bool | None = None, design: tuple[str, ...] = (), nlp_solver: str = "ipopt",
) -> tuple:
    """The cache key of one built NLP of problem (28). ``compiled`` None means
    :func:`tradespace.ocp.codegen.enabled` at the time of the call; the design variables
    (co-design) and the FATROP solver are build variants: an NLP with them is keyed
    apart, one without them has the key it always had."""
    key = (
        vehicle_key(vehicle), planet, n_intervals, substeps, tuple(sorted(limits)), smoothing,
        tuple(sorted((ipopt_options or {}).items())), objective,
        parking_alt_m if objective in ("mission", "gross_mass") else None,
        codegen.enabled() if compiled is None else bool(compiled),
    )
    if nlp_solver not in NLP_SOLVERS:
        raise ValueError(f"nlp_solver = {nlp_solver!r} is not allowed: use one of "
                         f"{list(NLP_SOLVERS)}")
    key = key + (("design", tuple(design)),) if design else key
    return key + (("nlp_solver", nlp_solver),) if nlp_solver != "ipopt" else key


class BuildCache:
    """Built NLPs of problem (28) by vehicle family, with the time spent building them."""

    def __init__(self):
        self._built: dict[tuple, MultipleShooting] = {}
        self._cleared_s = 0.0  # build time of entries dropped by clear()

    @property
    def build_s(self) -> float:
        """Total seconds spent building NLPs (graphs and IPOPT set-ups) through this
        cache since it was made; never decreases, also across :meth:`clear`."""
        return self._cleared_s + sum(ms.build_s for ms in self._built.values())

    def __len__(self) -> int:
        return len(self._built)

    def __contains__(self, key) -> bool:
        return key in self._built

    def clear(self) -> None:
        """Drop every built NLP (e.g. after a solve interrupted mid-build)."""
        self._cleared_s = self.build_s
        self._built.clear()

    def transcription(
        self, vehicle, planet: Planet = EARTH, n_intervals: int = 50, substeps: int = 1,
        limits: tuple[str, ...] = (), smoothing: float = 1e-6,
        ipopt_options: dict | None = None, objective: str = "interface",
        parking_alt_m: float = PARKING_ALT_M, compiled: bool | None = None,
        design: tuple[str, ...] = (), nlp_solver: str = "ipopt",
    ) -> MultipleShooting:
        """The built multiple-shooting NLP for this vehicle family (built on first use);
        ``compiled`` as for :class:`MultipleShooting`, ``design`` the vehicle fields that
        are decision variables (:func:`~tradespace.ocp.skip.skip_entry_spec`),
        ``nlp_solver`` "fatrop" for a :class:`~tradespace.ocp.stagewise.StagewiseShooting`."""
        key = transcription_key(vehicle, planet, n_intervals, substeps, limits, smoothing,
                                ipopt_options, objective, parking_alt_m, compiled, design,
                                nlp_solver)
        if key not in self._built:
            spec = skip_entry_spec(vehicle, planet, tuple(sorted(limits)), objective=objective,
                                   parking_alt_m=parking_alt_m, design=tuple(design))
            cls = StagewiseShooting if nlp_solver == "fatrop" else MultipleShooting
            self._built[key] = cls(spec, n_intervals, substeps, smoothing, ipopt_options,
                                   compiled=key[9])
        return self._built[key]


#: the process-wide cache used when a solver is given none
DEFAULT_CACHE = BuildCache()


def as_build_cache(cache: BuildCache | dict | None) -> BuildCache:
    """The BuildCache to use for ``cache``: the module default for None, the object
    itself, or, for a plain dict (deprecated, accepted for one release), a BuildCache
    kept inside the dict under :data:`DICT_KEY` (so clearing the dict drops it)."""
    if cache is None:
        return DEFAULT_CACHE
    if isinstance(cache, BuildCache):
        return cache
    if isinstance(cache, dict):
        warnings.warn("passing a dict as the solver cache is deprecated: pass a "
                      "tradespace.ocp.BuildCache", DeprecationWarning, stacklevel=3)
        bc = cache.get(DICT_KEY)
        if not isinstance(bc, BuildCache):
            bc = cache[DICT_KEY] = BuildCache()
        return bc
    raise TypeError(f"cache = {cache!r} is not allowed: use a BuildCache or None")


__all__ = ["DEFAULT_CACHE", "BuildCache", "as_build_cache", "transcription_key", "vehicle_key"]
