"""The Monte Carlo settings of a study: the ``[dispersions]`` and ``[guidance]`` tables.

A study with a ``[dispersions]`` table flies ``n`` dispersed, closed-loop copies of
every solved design (the samples). The settings are not job parameters: the nominal
runs keep the keys they have without them, so dispersions can be added to a study
that was already run. The samples of a run are keyed by (run key, sample index) and
:attr:`MonteCarlo.key`, the hash of every setting, so samples of other settings (another
sigma, another guidance law) are never mixed with them.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from typing import Any

from .jobs import KEY_LENGTH, MODEL_VERSION, canonical_json
from .parameters import MC_PARAMS


@dataclass(frozen=True)
class MonteCarlo:
    """The validated ``[dispersions]`` and ``[guidance]`` values (defaults filled in)."""

    dispersions: dict[str, Any]
    guidance: dict[str, Any]
    model_version: str = MODEL_VERSION

    @classmethod
    def from_values(cls, values: dict[str, Any] | None = None,
                    model_version: str = MODEL_VERSION) -> MonteCarlo:
        """Settings from checked values by name (the registry's defaults elsewhere)."""
        values = values or {}
        by = {s: {n: values.get(n, p.default) for n, p in MC_PARAMS.items() if p.section == s}
              for s in ("dispersions", "guidance")}
        return cls(by["dispersions"], by["guidance"], model_version)

    @property
    def n(self) -> int:
        return int(self.dispersions["n"])

    @property
    def settings(self) -> dict[str, Any]:
        """Every setting by name (``samples.mc_json``)."""
        return {"dispersions": dict(self.dispersions), "guidance": dict(self.guidance)}

    @property
    def key(self) -> str:
        """The key of these settings: the SHA-256 of their canonical JSON (``n``
        excluded: raising it keeps the samples drawn so far) and the model version."""
        disp = {k: v for k, v in self.dispersions.items() if k != "n"}
        text = canonical_json({"model_version": self.model_version, "dispersions": disp,
                               "guidance": self.guidance})
        return hashlib.sha256(text.encode()).hexdigest()[:KEY_LENGTH]


def sample_key(run_key: str, mc_key: str, index: int) -> str:
    """The key of sample ``index`` of run ``run_key`` under settings ``mc_key``."""
    text = canonical_json({"run": run_key, "mc": mc_key, "sample": int(index)})
    return hashlib.sha256(text.encode()).hexdigest()[:KEY_LENGTH]
