"""The score pipeline: files, entries, log-only scoring, and the weight-direction check."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from controllers.experiments.evaluation import EvaluationConfig
from controllers.experiments.scoring import ScoreSettings, score_controller, score_log, settings_for
from invopt.errors import ConfigError

TINY = EvaluationConfig(duration=1.5, settle=0.5, pushes=1, push_time=(0.8, 1.0),
                        noise_levels=(), terrains=("flat", "slope"))
TAU = "long-term evaluation (discount time constant tau)"
CRITERIA = ("stability", TAU, "adaptability", "simplicity", "efficiency",
            "optimality (simulation)", "optimality (linearised model)",
            "Q-gradient controller")


@pytest.fixture(scope="module")
def mpc_score(tmp_path_factory):
    out = tmp_path_factory.mktemp("score") / "mpc"
    lines = []
    result = score_controller("mpc", out, duration=3.0, vx=0.5,
                              settings=ScoreSettings(evaluation=TINY),
                              progress=lambda k, text: lines.append((k, text)))
    return out, result, lines


@pytest.mark.slow
def test_score_mpc_writes_the_three_files(mpc_score):
    out, result, lines = mpc_score
    for name in ("report.html", "recording.rrd", "scorecard.json"):
        assert (out / name).stat().st_size > 0
    # 4: protocol run, pooled fit, standard-only fit, MPC class; 5: Q-gradient, MPC re-run
    assert [k for k, _ in lines] == [1, 2, 3, 4, 4, 4, 4, 5, 5, 6]
    card = json.loads((out / "scorecard.json").read_text())
    names = [e["criterion"] for e in card["scorecard"]]
    assert names[:-2] == list(CRITERIA)
    assert names[-2:] == ["Q-gradient controller, 0.5x command", "MPC weights (inverse KKT)"]
    assert "command vx 0.25 m/s" in card["scorecard"][-2]["method"]
    assert card["qgradient"]["extra"][0]["command"] == [0.25, 0.0, 0.0]
    assert card["model"] == "single rigid body" and card["model_key"] == "srb"
    assert card["resimulated"] is True
    assert set(card["weights"][0]) >= {"term", "value", "low", "high", "identified"}
    by = {e["criterion"]: e for e in card["scorecard"]}
    assert by["stability"]["value"] == 1.0  # a gentle push at 0.5 m/s
    assert by[TAU]["value"] == pytest.approx(result.data.tau, rel=1e-3)
    assert "relative to flat" in by["adaptability"]["method"]
    # the median tick over the 2 ms period, from the logged per-tick times (its speed is
    # measured by bench/sim_mpc.py, not asserted here)
    # the 99th percentile of the thread CPU time per tick, Numba's compiling ticks excluded
    frame = result.log.frame
    ct = frame["sim.compute_cpu_time"].to_numpy()[frame["sim.jit"].to_numpy() == 0]
    hz = result.log.meta.control_hz
    assert by["efficiency"]["value"] == round(float(np.percentile(ct, 99)) * hz, 4) > 0
    assert by["efficiency"]["passed"] is bool(np.percentile(ct, 99) <= 1.0 / hz)
    assert "Q-gradient" in by["optimality (simulation)"]["method"]
    html = (out / "report.html").read_text()
    assert "single rigid body" in html and "Q-gradient" in html
    assert card["qgradient"]["J_controller"] < 0
    # The MPC's plans are logged: the exact inverse-KKT answer stands beside the Q fit.
    kkt = card["inverse_kkt"]
    assert kkt["explained"] and kkt["source"] == "logged plans"
    assert by["MPC weights (inverse KKT)"]["passed"] is True
    assert any("inverse KKT" in line for line in card["verdict"])
    assert "MPC weights (inverse KKT)" in html
    # issue 13 item 3: the exact class leads the verdict; the others are a table
    classes = card["classes"]
    assert classes["leading"] == "mpc-kkt" and card["verdict"][0].startswith("Exact inverse KKT")
    assert "the MPC weights z and yaw most" in card["verdict"][0]
    assert [r["key"] for r in classes["ranked"]] == ["mpc-kkt", "srb-lqr"]
    assert classes["ranked"][0]["closed_loop_survived"] is True
    assert "identification run" in classes["protocol"]
    assert [p["part"] for p in classes["parts"]] == ["standard scenario", "protocol", "pooled"]
    assert card["classes_table"][0]["supported"] is True
    # issue 14: configured weights beside the recovered ones, in the JSON and the page
    conf = {r["term"]: r for r in card["configured"]}
    total = sum(result.log.meta.controller_config["state_weights"])
    assert conf["z"]["configured"] == pytest.approx(
        result.log.meta.controller_config["state_weights"][5] / total)
    assert abs(conf["z"]["error"]) < 1e-6 and abs(conf["yaw"]["error"]) < 1e-6
    assert 'id="configured"' in html and 'id="classes"' in html


@pytest.mark.slow
def test_recording_verifies(mpc_score):
    from reports.rerun import recording_summary

    out, _, _ = mpc_score
    summary = recording_summary(out / "recording.rrd")
    assert summary.has_blueprint
    reproduced = [p for p in summary.entities if p.startswith("/world/grf_reproduced/")]
    assert len(reproduced) == 4 and all(summary.entities[p] > 10 for p in reproduced)


@pytest.mark.slow
def test_reproduced_forces_give_the_fit_r2(mpc_score):
    """The report's reproduced forces are the fitted policy: their R^2 on the logged
    stance forces, computed here per sample, equals the estimator's own score of the log
    (its predict; the fit itself pooled the identification protocol, so r2_ is the pooled
    logs')."""
    from controllers.experiments import score_analysis as sa

    _, result, _ = mpc_score
    est = result.estimator
    s = sa.samples(est, result.log)
    F, F_hat = s.F.reshape(-1, 4, 3), sa.reproduced(est, s)
    c = s.contact
    ssr = np.sum(((F - F_hat) ** 2)[c])
    mean = np.array([F[c[:, f], f].mean(0) for f in range(4)])
    sst = sum(np.sum((F[c[:, f], f] - mean[f]) ** 2) for f in range(4))
    assert 1 - ssr / sst == pytest.approx(est.score(result.log), rel=1e-6, abs=1e-9)
    shown = {tr.name: tr.lines[1][1] for tr in result.data.forces}
    assert len(shown) == 12  # x, y and z of every foot (issue 14)
    for i, foot in enumerate(result.log.meta.feet):
        for k, axis in enumerate("xyz"):
            np.testing.assert_allclose(shown[f"{foot} f_{axis}"], F_hat[:, i, k])
    t0, t1 = result.data.force_zoom  # two gait cycles of the trot
    assert 0.4 < t1 - t0 < 1.2 and result.data.force_zoom_label == "two gait cycles"


@pytest.mark.slow
def test_score_log_of_an_unregistered_controller(tmp_path, mpc_score):
    from invopt.log import Log

    _, result, _ = mpc_score
    # the same run under another controller name: nothing can be re-simulated
    path = tmp_path / "renamed.parquet"
    log = Log(result.log.frame, dataclasses.replace(result.log.meta, controller="my-ctrl"))
    log.write(path)
    lines = []
    res = score_log(path, tmp_path / "out", ScoreSettings(evaluation=TINY),
                    progress=lambda k, text: lines.append(text))
    by = {e.criterion: e for e in res.data.scorecard}
    for name in ("stability", "adaptability"):
        assert by[name].value is None and by[name].method.startswith("not measured: log only")
    assert "not a registered controller" in by["stability"].method
    assert by["Q-gradient controller"].value is None
    assert "log only" in by["optimality (simulation)"].method
    # the log's own fit stands without re-simulation: the same fit as the registered run's
    # on that log alone (the registered run pools its identification protocol)
    from controllers.experiments.scoring import _fit, _rerun_setup

    alone = _fit(_rerun_setup(result.log), ScoreSettings())
    assert res.estimator is not None
    assert res.estimator.r2_ == pytest.approx(alone.r2_, rel=1e-9)
    assert res.summary["classes"]["ranked"][0]["closed_loop"] == "not run"
    assert by["simplicity"].value == round(res.estimator.r2_, 4)
    assert res.summary["resimulated"] is False
    assert (tmp_path / "out" / "report.html").exists()


def test_stand_oracle_refuses_a_locomotion_controller(go2):
    from controllers.experiments.stand_oracle import configured_gain

    with pytest.raises(ConfigError, match="expected a stand"):
        configured_gain(go2, "mpc", None, ())


def test_settings_errors():
    with pytest.raises(ConfigError, match="expected 'standard', 'short' or 'none'"):
        settings_for("huge")
    with pytest.raises(ConfigError, match="workers: expected >= 1"):
        settings_for("short", workers=0)
    assert settings_for("none").evaluate is False
    assert settings_for("short").evaluation.pushes == 2


@pytest.mark.slow
def test_doubling_the_height_weight_raises_the_recovered_height_weight(go2):
    """MPC trots (4 s, 1 m/s) with the default state weights and with the z weight doubled:
    the MPC's own weights (inverse KKT on its plans, the exact answer) follow the config,
    and the discounted-LQR class on the single rigid body, which does not describe a
    10-step receding horizon, does not claim an answer it cannot support."""
    from controllers.experiments.registry import get_entry
    from controllers.sim import SimConfig, Simulator
    from invopt.inverse.estimator import InverseLQR
    from invopt.inverse.kkt import InverseKKT

    entry = get_entry("mpc")
    base = entry.apply_command(entry.default_config(go2), vx=1.0)
    shares = []
    for factor in (1.0, 2.0):
        w = list(base.mpc.state_weights)
        w[5] *= factor
        config = base.with_mpc(state_weights=tuple(w))
        log = Simulator(go2, SimConfig(duration=4.0, initial="stand")).run(
            entry.make(go2, config)).log
        kkt = InverseKKT().fit(log)
        shares.append(kkt.weights_["z"] / sum(kkt.state_weights()))
        assert shares[-1] == pytest.approx(w[5] / sum(w), rel=1e-4)
        lqr = InverseLQR(model="srb").fit(log)
        assert not lqr.explained_ or not lqr.identified_["z"], lqr.verdict_
    assert shares[1] > shares[0], shares


@pytest.mark.slow
def test_fitted_q_gradient_trots_at_half_and_full_speed(go2):
    """Issue 5 acceptance: fit the MPC's 10 s trot at 1 m/s; the fitted policy explains
    >= 80 % of the stance-force variance, and the Q-gradient controller of the fitted Q
    trots 10 s at 0.5 and 1.0 m/s without falling, velocity error <= 1.5x the MPC's."""
    from controllers.experiments.evaluation import trial_metrics
    from controllers.experiments.registry import get_entry
    from controllers.qgradient import QFunction, QGradientController
    from controllers.sim import SimConfig, Simulator
    from invopt.inverse.estimator import InverseLQR

    entry = get_entry("mpc")
    base = entry.default_config(go2)
    sim = SimConfig(duration=10.0, initial="stand")
    trot = entry.apply_command(base, vx=1.0)
    mpc_logs = {1.0: Simulator(go2, sim).run(entry.make(go2, trot)).log}
    est = InverseLQR(model="srb").fit(mpc_logs[1.0])
    assert est.r2_ >= 0.8, est.r2_
    qf = QFunction.from_estimator(est)
    for vx in (0.5, 1.0):
        config = entry.apply_command(base, vx=vx)
        if vx not in mpc_logs:
            mpc_logs[vx] = Simulator(go2, sim).run(entry.make(go2, config)).log
        q = Simulator(go2, sim).run(QGradientController(go2, config, qf))
        assert not q.fell, (vx, q.log.meta.fall)
        e_q = trial_metrics(q.log, go2, config, None, 1.0)[0]
        e_m = trial_metrics(mpc_logs[vx], go2, config, None, 1.0)[0]
        assert e_q <= 1.5 * e_m, (vx, e_q, e_m)


@pytest.mark.slow
@pytest.mark.parametrize("controller", ["position", "impedance"])
def test_stand_controllers_get_a_joint_space_verdict(tmp_path, controller):
    """Issue 5: the stand logs do not excite the joints independently (the feet are
    planted); the fit runs on the excited subspace and the verdict names what is not
    identified, instead of refusing."""
    res = score_controller(controller, tmp_path / controller, settings=settings_for("short"),
                           progress=lambda k, text: None)
    card = json.loads((tmp_path / controller / "scorecard.json").read_text())
    assert card["fit_error"] is None and res.estimator is not None
    assert card["model_key"] == "joint" and len(card["weights"]) == 36
    assert card["r2"] is not None and 0 < card["r2"] <= 1
    by = {e["criterion"]: e for e in card["scorecard"]}
    assert by["simplicity"]["value"] == pytest.approx(card["r2"], abs=1e-3)
    exc = card["excitation"]
    assert 0 < exc["rank"] < exc["n"] == 24 and exc["unexcited"]
    assert set(exc["unexcited"]) <= {w["term"] for w in card["weights"]}
    text = " ".join(card["verdict"])
    assert "no reward could be fitted" not in text
    assert "not identified because not excited" in text and "every foot planted" in text
    assert f"excites {exc['rank']} of 24 state directions" in text
    # what the data leave open is reported open, never as a bare point estimate
    assert any(not w["identified"] for w in card["weights"])
    assert card["r2"] >= 0.8 or "caution" in text
    assert "not identified because not excited" in (tmp_path / controller /
                                                    "report.html").read_text()
    # issue 13 item 5: the configured joint-space gain is the oracle of the log fit
    oracle = card["classes"]["gain_oracle"]
    assert 0 <= oracle["gain_error_excited"] < 1 and oracle["excited_rank"] == exc["rank"]
    assert any(v.startswith("Configured gain as oracle") for v in card["verdict"])
    assert card["verdict"][0].startswith(("No class of the toolkit explains",
                                          "Discounted infinite-horizon LQR on the joint"))
    assert "held-out r2" in card["verdict"][0]
    # the comparison itself: the configured gain in place of the regressed one matches to 0
    from controllers.experiments.scoring import _rerun_setup
    from controllers.experiments.stand_oracle import configured_gain, gain_oracle

    est, run = res.estimator, _rerun_setup(res.log)
    Kq, Kd = configured_gain(run.robot, controller, run.config, tuple(est.reduced_.joint_names))
    if controller == "position":
        np.testing.assert_array_equal(np.diag(Kq), [run.config.kp[i % 3] for i in range(12)])
    est.K_regressed_ = np.hstack([Kq, Kd @ np.linalg.inv(est.reduced_.M)])
    assert gain_oracle(est, run.robot, controller, run.config)["gain_error_excited"] < 1e-12


@pytest.mark.slow
def test_evaluation_on_a_pool_beside_the_fits_gives_the_sequential_results(tmp_path,
                                                                          monkeypatch):
    """``workers=None`` (the CLI's default): the evaluation trials run on a forked pool
    while this process fits; the scorecard is the one of the sequential run."""
    import math

    monkeypatch.setattr("invopt.parallel.spare_cores", lambda: 1)  # as on two cores

    cards, lines = {}, {}
    for workers in (None, 1):
        seen: list[str] = []
        score_controller("position", tmp_path / str(workers), duration=2.0,
                         settings=settings_for("short", workers=workers),
                         progress=lambda k, text, seen=seen: seen.append(text))
        cards[workers] = json.loads((tmp_path / str(workers) / "scorecard.json").read_text())
        lines[workers] = seen

    def entries(card):
        keep = ("stability", "adaptability")
        return [{k: v for k, v in e.items() if not (isinstance(v, float) and math.isnan(v))}
                for e in card["scorecard"] if e["criterion"] in keep]

    assert entries(cards[None]) == entries(cards[1])
    assert len(entries(cards[1])) == 2
    assert any("beside the fits" in t for t in lines[None])
    assert not any("beside the fits" in t for t in lines[1])
    assert "stability" in cards[None]["timings_s"] and "evaluation_wait" in cards[None][
        "timings_s"]
