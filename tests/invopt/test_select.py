"""Class selection: ranking, the headline sentence, disagreements, held-out folds."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from invopt.inverse.classes import Candidate
from invopt.inverse.select import (
    class_rows,
    closed_loop_ok,
    disagreements,
    headline,
    rank,
    supported,
)
from invopt.inverse.verdict import component_r2, time_folds

TERMS = ("roll", "pitch", "yaw", "x", "y", "z", "wx", "wy", "wz", "vx", "vy", "vz")


def cand(key, weights, r2, closed=None, exact=False, ident=True, name=None):
    w = dict(zip(TERMS, weights, strict=True))
    w["force"] = 1e-7
    return Candidate(key=key, name=name or key, weights=w,
                     intervals={k: (0.99 * v, 1.01 * v) for k, v in w.items()},
                     identified={k: ident for k in w}, state_terms=TERMS,
                     normalisation="state weights sum to 1", r2_heldout=r2,
                     heldout_how=f"held-out r2 {r2:.4f} over 5 contiguous time folds",
                     exact=exact, closed_loop=closed, closed_loop_reason="not run here")


MPC = (0.00383, 0.00383, 0.153, 0.0306, 0.0306, 0.766, 0, 0, 0.00459, 0.00306, 0.00306,
       0.00153)
SRB = (0.001, 0.001, 0.01, 0.03, 0.3, 0.6, 0, 0, 0, 0.01, 0.01, 0.001)
OK = {"survived": True, "ratio": 1.0}


def test_the_exact_supported_class_leads_and_names_its_top_weights():
    kkt = cand("mpc-kkt", MPC, 1.0, OK, exact=True, name="Exact inverse KKT on 400 logged plans")
    srb = cand("srb-lqr", SRB, 0.95, OK, ident=False, name="Discounted LQR (tau 0.1 s)")
    ranked = rank([srb, kkt])
    assert [c.key for c in ranked] == ["mpc-kkt", "srb-lqr"]
    head = headline(ranked, "MPC")
    assert head.startswith("Exact inverse KKT on 400 logged plans: the MPC weights z and yaw "
                           "most (z 0.766 [0.758, 0.774], yaw 0.153")
    assert "exact (the controller's own plans" in head and "ahead of Discounted LQR" in head
    # where the two disagree: the SRB class puts y second, the MPC fifth (tied with x)
    (dis,) = disagreements(ranked)
    assert "weights z and y most" in dis and "y (rank" in dis and "finite horizon" in dis
    rows = class_rows(ranked)
    assert [r["rank"] for r in rows] == [1, 2] and rows[0]["top_weights"] == ["z", "yaw"]
    assert rows[1]["weights_identified"] == 0


def test_a_failed_closed_loop_run_loses_to_a_passing_one():
    fell = cand("mpc-output", MPC, 0.999, {"survived": False, "ratio": 3.0})
    slow = cand("srb-lqr", SRB, 0.95, {"survived": True, "ratio": 1.6})
    good = cand("srb-lqr", SRB, 0.93, {"survived": True, "ratio": 1.2})
    assert closed_loop_ok(fell) is False and closed_loop_ok(slow) is False
    assert closed_loop_ok(cand("x", MPC, 1.0)) is None
    assert not supported(fell) and not supported(slow) and supported(good)
    assert rank([fell, slow, good])[0] is good


def test_no_supported_class_says_so_and_names_the_part():
    weak = cand("srb-lqr", SRB, 0.62, {"survived": False, "ratio": math.nan})
    head = headline(rank([weak]), unexplained="event-based lift-off")
    assert head.startswith("No class of the toolkit explains this controller (event-based "
                           "lift-off): none predicts held-out forces with r2 >= 0.9")
    assert "held-out r2 0.62" in head and "falls" in head


def test_error_paths():
    with pytest.raises(ValueError, match="no candidate class was fitted"):
        rank([])
    with pytest.raises(ValueError, match="expected k >= 2 folds"):
        time_folds(np.arange(10), 10, 1)


def test_time_folds_are_contiguous_and_cover_the_log():
    ticks = np.arange(0, 1000, 13)
    folds = time_folds(ticks, 1000, 5)
    assert sum(f.sum() for f in folds) == ticks.size
    assert all(ticks[f].max() < ticks[g].min() for f, g in itertools.pairwise(folds))
    assert ticks[folds[1]].min() >= 200 > ticks[folds[0]].max()


def test_component_r2_uses_each_components_mean():
    y = np.array([1.0, 3.0, 10.0, 14.0])
    comp = np.array([0, 0, 1, 1])
    ssr, sst = component_r2(y, y + 1.0, comp)
    assert ssr == 4.0 and sst == 2.0 + 8.0
