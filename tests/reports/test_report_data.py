"""ReportData: the input contract of every renderer validates what it is given."""

from __future__ import annotations

import dataclasses
import json
import math
from importlib import metadata

import numpy as np
import pytest
from conftest import make_trot_log

from reports.data import (
    PACKAGES,
    Provenance,
    ReportData,
    ReportDataError,
    ScoreEntry,
    Trace,
    Weight,
    package_versions,
    provenance_from_log,
)


def _data(**kw) -> ReportData:
    base = dict(title="t", controller="c", model="joint space", reward_class="diagonal",
                verdict=("v",), weights=(Weight("a", 1.0),), normalisation="a = 1",
                tau=0.5, r2=0.9)
    base.update(kw)
    return ReportData(**base)


def test_weight_accepts_an_interval_containing_the_estimate_and_an_open_upper_end():
    w = Weight("height", 2.0, 1.0, math.inf, identified=False)
    assert w.high == math.inf and not w.identified


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"value": math.nan}, "expected a finite number"),
        ({"value": 1.0, "low": 0.5}, "give both low and high"),
        ({"value": 1.0, "low": 1.5, "high": 2.0}, "interval must contain"),
        ({"value": 1.0, "low": 2.5, "high": 2.0}, "expected low <= high"),
        ({"value": 1.0, "group": "cost"}, "group must be 'state' or 'force'"),
    ],
)
def test_weight_rejects_inconsistent_values(kwargs, match):
    with pytest.raises(ReportDataError, match=match):
        Weight("height", **kwargs)


def test_score_entry_turns_a_non_finite_value_into_not_measured_saying_so():
    e = ScoreEntry("stability", math.inf, "survival", "pushes", passed=True)
    assert e.value is None and e.passed is None
    assert e.method == "not measured: the computation gave inf (a failed fit or solve); pushes"
    nan = ScoreEntry("simplicity", math.nan, "R^2", "r2", passed=False)
    assert nan.value is None and nan.passed is None and "gave nan" in nan.method


def test_score_entry_not_measured_cannot_fail_and_old_files_still_load(tmp_path):
    with pytest.raises(ReportDataError, match="a not-measured entry .* cannot fail; give the"):
        ScoreEntry("optimality (linearised model)", None, "", "unstable", False)
    with pytest.raises(ReportDataError, match="a not-measured entry .* cannot pass; give the"):
        ScoreEntry("stability", None, "", "pushes", True)
    old = ScoreEntry.from_json({"criterion": "optimality", "value": None, "unit": "",
                                "method": "unbounded", "passed": False})
    assert old.passed is None and old.method.startswith("(marked fail without a value")


def test_weight_reads_a_nan_interval_end_as_unbounded_and_json_ends_as_numbers():
    w = Weight("height", 2.0, math.nan, math.nan)
    assert (w.low, w.high) == (-math.inf, math.inf)
    back = Weight.from_json({"term": "height", "value": 2, "low": "-inf", "high": "nan",
                             "identified": False, "group": "state"})
    assert (back.low, back.high, back.value) == (-math.inf, math.inf, 2.0)
    assert Weight.from_json({"term": "h", "value": 1.0, "low": None, "high": None,
                             "identified": True, "group": "force"}).low is None


def test_scorer_and_report_share_one_record_type():
    import invopt.score
    import invopt.score_record
    import reports.data

    assert reports.data.ScoreEntry is invopt.score.ScoreEntry is invopt.score_record.ScoreEntry
    assert reports.data.Weight is invopt.score.Weight is invopt.score_record.Weight
    rows = invopt.score.weight_rows({"z": 1.0, "fz": 0.5}, {"z": (math.nan, None)}, ("fz",))
    assert rows[0] == Weight("z", 1.0, -math.inf, math.inf, False, "state")
    assert rows[1] == Weight("fz", 0.5, -math.inf, math.inf, False, "force")
    entry = invopt.score.horizon_entry(0.3, "fitted")
    assert isinstance(entry, ScoreEntry) and _data(scorecard=(entry,)).scorecard == (entry,)


def test_trace_copies_and_freezes_its_arrays():
    t = np.arange(5.0)
    y = np.ones(5)
    tr = Trace.pair("f", "N", t, y, 2 * y)
    y[0] = 99.0
    assert tr.lines[0][1][0] == 1.0 and [label for label, _ in tr.lines] == [
        "logged", "reproduced"]
    with pytest.raises(ValueError, match="read-only"):
        tr.t[0] = 3.0


@pytest.mark.parametrize(
    ("t", "lines", "match"),
    [
        (np.arange(1.0), (("a", np.ones(1)),), "N >= 2"),
        (np.array([0.0, 1.0, 1.0]), (("a", np.ones(3)),), "strictly increasing"),
        (np.arange(3.0), (), "at least one line"),
        (np.arange(3.0), (("a", np.ones(4)),), r"expected shape \(3,\) like t, found \(4,\)"),
    ],
)
def test_trace_rejects_bad_arrays(t, lines, match):
    with pytest.raises(ReportDataError, match=match):
        Trace("f", "N", t, lines)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"model": "srb"}, "model: expected one of 'single rigid body', 'joint space'"),
        ({"verdict": "one sentence"}, "tuple of sentences"),
        ({"tau": 0.0}, "time constant > 0"),
        ({"tau": math.nan}, "tau: expected a finite number"),
        ({"r2": 1.5}, "r2: expected a value <= 1"),
        ({"weights": (Weight("a", 1.0), Weight("a", 2.0))}, r"duplicate terms \['a'\]"),
        ({"scorecard": ("stability",)}, r"scorecard\[0\]: expected a ScoreEntry, found str"),
        ({"forces": (np.ones(3),)}, r"forces\[0\]: expected a Trace"),
    ],
)
def test_report_data_rejects_inconsistent_fields(kwargs, match):
    with pytest.raises(ReportDataError, match=match):
        _data(**kwargs)


def test_report_data_is_frozen_and_turns_lists_into_tuples():
    d = _data(verdict=["a", "b"], weights=[Weight("x", 1.0)])
    assert d.verdict == ("a", "b") and isinstance(d.weights, tuple)
    with pytest.raises(dataclasses.FrozenInstanceError):
        d.title = "other"


def test_summary_is_json_and_keeps_the_numbers(example_report_data):
    summary = json.loads(json.dumps(example_report_data.summary(), allow_nan=False))
    assert summary["tau"] == 0.42 and summary["r2"] == 0.91
    assert [w["term"] for w in summary["weights"]][:2] == ["height", "forward velocity"]
    roll = next(w for w in summary["weights"] if w["term"] == "roll")
    assert roll["high"] == "inf" and roll["identified"] is False
    assert len(summary["scorecard"]) == 6 and summary["scorecard"][2]["value"] is None


def test_package_versions_match_importlib_metadata():
    versions = package_versions()
    assert list(versions) == list(PACKAGES)
    assert versions["numpy"] == metadata.version("numpy") == np.__version__
    assert versions["rerun-sdk"] == metadata.version("rerun-sdk")
    assert package_versions(("no-such-distribution-xyz",)) == {
        "no-such-distribution-xyz": "not installed"}


def test_provenance_from_log_carries_the_metadata_and_the_duration():
    log = make_trot_log(duration=1.0, hz=100.0)
    prov = provenance_from_log(log, versions={"numpy": "1"})
    assert isinstance(prov, Provenance)
    assert prov.metadata["robot"] == "go2" and prov.metadata["control_hz"] == 100.0
    assert prov.metadata["samples"] == 100
    assert prov.metadata["duration_s"] == pytest.approx(0.99)
    assert prov.versions == {"numpy": "1"} and prov.generated.endswith("+00:00")


def test_importing_the_renderers_imports_nothing_heavy():
    import subprocess
    import sys

    code = ("import sys, reports.data, reports.html, reports.console, reports.figures, "
            "reports.rerun; heavy = [m for m in ('matplotlib', 'rerun', 'pinocchio', 'jinja2', "
            "'mujoco', 'cvxpy') if m in sys.modules]; print(heavy); sys.exit(bool(heavy))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr
