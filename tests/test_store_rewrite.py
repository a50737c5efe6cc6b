"""A key written again (by direct use of the writer) reads as its latest copy before
any compaction: the runs row with the later ``finished_at`` and the nodes of the later
trajectory, never a mix of the two copies or the older one. Within one batch the writer
keeps the later copy; across uncompacted files the reader does."""

from __future__ import annotations

import datetime as dt

import numpy as np
import pytest

from tradespace.store import Store

pytestmark = pytest.mark.property


def _row(key: str, dv: float, t: float) -> dict:
    return dict(key=key, study="s", status="ok", solver_status="Solve_Succeeded",
                message="", n_arms=8, delta_i_target_deg=5.0, dv_total_mps=dv,
                finished_at=dt.datetime.fromtimestamp(t, dt.timezone.utc))


def _traj(alt_km: float, n: int = 11) -> dict:
    tr = {"node": np.arange(n), "t_s": np.linspace(0, 100, n), "alt_km": np.full(n, alt_km),
          "alpha_deg": np.append(np.full(n - 1, 9.0), np.nan)}
    for j in range(1, 9):
        tr[f"arm{j}_deg"] = np.append(np.full(n - 1, 18.0), np.nan)
    return tr


def _latest(store: Store) -> None:
    """Key "a" reads as its second copy (ΔV 2, altitude 95 km at all 11 nodes)."""
    runs = store.read_runs("s").set_index("key")
    assert runs.index.is_unique and runs.loc["a", "dv_total_mps"] == 2.0
    nodes = store.read_trajectory("s", "a")
    assert sorted(nodes.node) == list(range(11))
    assert (nodes.alt_km == 95.0).all()


def test_written_twice_in_one_batch(tmp_path):
    store = Store(tmp_path, durable=False)
    w = store.open("s")
    w.write(_row("a", 1.0, 1e9 + 1), _traj(80.0))
    w.write(_row("a", 2.0, 1e9 + 2), _traj(95.0))
    w.write(_row("b", 5.0, 1e9 + 3), _traj(70.0))
    w.flush()                                    # one batch, no compaction yet
    _latest(store)
    w.close()
    _latest(store)


def test_written_in_two_sessions_before_compaction(tmp_path):
    store = Store(tmp_path, durable=False)
    for dv, alt in ((1.0, 80.0), (2.0, 95.0)):
        w = store.open("s")
        w.write(_row("a", dv, 1e9 + dv), _traj(alt))
        w.write(_row(f"b{dv:g}", 5.0, 1e9 + 3), _traj(70.0))
        w.close(compact=False)
    assert len(list((tmp_path / "s").rglob("*.parquet"))) >= 4   # the copies are on disk
    _latest(store)
