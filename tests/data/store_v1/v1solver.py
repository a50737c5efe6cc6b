"""Closed-form stand-in that fails like IPOPT at one point and raises at another."""
from tradespace.pipeline.standin import closed_form_solve as _cf


def solve(params, warm=None, *, cache=None):
    res = _cf(params, warm, cache=cache)
    di = params.get("delta_i_target_deg")
    if di == 6:
        res.run.update(status="failed", solver_status="Maximum_Iterations_Exceeded",
                       message="IPOPT: Maximum_Iterations_Exceeded",
                       delta_i_deg=5.1)
        res.warm = None
    if di == 8:
        raise RuntimeError("stand-in crash")
    return res


solve.warm_from_trajectory = _cf.warm_from_trajectory
