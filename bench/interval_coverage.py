"""Coverage of the confidence intervals: do the nominal 95 % intervals hold the truth?

Seeded trials over the classes of the inverse LQR (systems generated here from known
weights; the acceptance check uses systems this script never sees) and, when
``bench/coverage_mpc.py`` is present, the inverse MPC's. For every class:

* ``coverage``: share of (trial, weight) pairs whose 95 % interval holds the truth
  (target >= 0.90);
* ``simultaneous``: share of trials where every interval holds it;
* ``identified``: how many weights were called identified, their median relative
  error (target <= 2 % at 5 % force noise) and the share of trials with a confident
  wrong answer (identified, truth outside, error > 20 %; target <= 2 %);
* ``tau_coverage``: share of trials whose tau interval holds the true tau;
* ``explained``: share of trials the held-out test calls explained (the class is the
  true one in every class here except ``saturated``, where only the unsaturated part
  is).

Run ``OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/interval_coverage.py [--trials N]``; it writes
``bench/results/coverage.json``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from invopt.inverse import InverseLQR  # noqa: E402
from invopt.io import atomic_write, dumps  # noqa: E402
from invopt.models import LinearModel  # noqa: E402
from invopt.testing.synthetic import closed_loop, random_system  # noqa: E402

RESULT = ROOT / "bench" / "results" / "coverage.json"


@dataclasses.dataclass(frozen=True)
class Case:
    """One class of trials."""

    name: str
    n: int
    m: int
    tau: float | None = 0.5  # true discount (None: undiscounted)
    fit_tau: str | float = "auto"
    structure: str = "diagonal"
    force_noise: float = 0.05
    state_noise: float = 0.0
    state_noise_in_loop: bool = True  # the controller acts on the measured state
    saturation: float = 0.0  # share of the largest |u| clipped (0: none)
    samples: int = 10_000


CASES = (
    Case("single_input_tau_auto", 4, 1),
    Case("single_input_6_tau_auto", 6, 1),
    Case("multi_input_force5", 6, 2),
    Case("multi_input_force20", 6, 3, force_noise=0.20),
    Case("multi_input_tau_infinite", 6, 2, tau=None),
    Case("full_structure_tau_fixed", 4, 2, fit_tau=0.5, structure="full"),
    Case("full_structure_tau_auto", 4, 2, structure="full"),
    Case("state_noise5_in_loop", 6, 2, state_noise=0.05),
    Case("state_noise20_in_loop", 6, 2, state_noise=0.20),
    Case("state_noise5_log_only", 6, 2, state_noise=0.05, state_noise_in_loop=False),
    Case("state_noise20_log_only", 6, 2, state_noise=0.20, state_noise_in_loop=False),
    Case("saturated", 6, 2, saturation=0.85),
)


def _linear(A, B) -> LinearModel:
    n, m = B.shape
    return LinearModel(A, B, np.eye(n), tuple(f"x{i}" for i in range(n)),
                       tuple(f"u{i}" for i in range(m)))


def _full_truth(s, rng):
    """A random full PSD reward (rank-deficient H_X, full-rank H_F) and its gain."""
    from invopt.lqr import care

    n, m = s.B.shape
    for _ in range(100):  # a loop that is also stable undiscounted (the log stays bounded)
        L = rng.standard_normal((n, n - 1)) * 10 ** rng.uniform(-1, 1, n - 1)
        H_X = L @ L.T / n + 1e-3 * np.eye(n)
        M = rng.standard_normal((m, m))
        H_F = M @ M.T / m + 0.3 * np.eye(m)
        _P, K = care(s.A, s.B, H_X, H_F, s.tau)
        if np.linalg.eigvals(s.A - s.B @ K).real.max() < -1e-3:
            return H_X, H_F, K
    raise RuntimeError("no stable full reward found")


def _simulate(s, K, case: Case, rng, N: int):
    """Closed loop with state measurement noise in the loop and/or saturation (zero-order
    hold, dt a tenth of the fastest closed-loop time constant)."""
    from scipy.linalg import expm

    n, m = s.B.shape
    Acl = s.A - s.B @ K
    dt = 0.1 / float(np.abs(np.linalg.eigvals(Acl)).max())
    M = expm(np.block([[s.A, s.B], [np.zeros((m, n + m))]]) * dt)
    Ad, Bd = M[:n, :n], M[:n, n:]
    # scale of the unsaturated forces (for the limit) and of the states (for the noise)
    x_ref, F_ref, _ = closed_loop(dataclasses.replace(s, K=K), 4000, seed=int(rng.integers(1e9)),
                                  offset=False)
    sx, su = x_ref.std(0), F_ref.std(0)
    umax = case.saturation and np.quantile(np.abs(F_ref), case.saturation, axis=0)
    k = rng.standard_normal(m) * 0.3 * su
    x = np.zeros(n)
    X, U = np.empty((N, n)), np.empty((N, m))
    w = rng.standard_normal((N, n)) * np.sqrt(dt)
    v = rng.standard_normal((N, n)) * case.state_noise * sx
    e = rng.standard_normal((N, m)) * case.force_noise * su  # command noise, before the limit
    for i in range(N):
        meas = x + v[i]
        u = k - K @ (meas if case.state_noise_in_loop else x) + e[i]
        if case.saturation:
            u = np.clip(u, -umax, umax)  # the logged command sits exactly on the limit
        X[i], U[i] = meas, u
        x = Ad @ x + Bd @ u + w[i]
    return X, U


def trial(case: Case, seed: int) -> dict:
    """One fit; per-weight records and the trial's figures."""
    rng = np.random.default_rng(10_000 + seed)
    s = random_system(case.n, case.m, tau=case.tau if case.tau is not None else 0.5,
                      seed=seed)
    if case.tau is None:
        from invopt.lqr import care

        P, K = care(s.A, s.B, s.H_X, s.H_F, None)
        s = dataclasses.replace(s, tau=None, P=P, K=K)
    if case.structure == "full":
        H_X, H_F, K = _full_truth(s, rng)
    else:
        H_X, H_F, K = s.H_X, s.H_F, s.K
    simple = not (case.state_noise or case.saturation)
    if simple:
        x, F, _ = closed_loop(dataclasses.replace(s, K=K), case.samples,
                              force_noise=case.force_noise, seed=seed)
    else:
        x, F = _simulate(s, K, case, rng, case.samples)
        if not np.all(np.isfinite(x)) or np.abs(x).max() > 1e3 * x[: len(x) // 10].std():
            return trial(case, seed + 1000)  # the limit lost an unstable mode: another system
    est = InverseLQR(structure=case.structure, tau=case.fit_tau)
    start = time.perf_counter()
    est.fit_arrays(x, F, _linear(s.A, s.B))
    wall = time.perf_counter() - start
    st = est.structure_
    truth = st.theta_from(H_X, H_F)
    truth = st.normalise(truth)
    rows = []
    for (term, value), tr in zip(est.weights_.items(), truth, strict=True):
        lo, hi = est.intervals_[term]
        rows.append({"class": case.name, "weight": term, "truth": float(tr),
                     "estimate": float(value), "low": lo, "high": hi,
                     "identified": bool(est.identified_[term])})
    tlo, thi = est.tau_interval_
    true_tau = math.inf if case.tau is None else case.tau
    return {"rows": rows, "tau_in": bool(tlo <= true_tau <= thi) if case.fit_tau == "auto"
            else None, "explained": bool(est.explained_), "wall_s": wall,
            "saturation": float(est.saturation_)}


def summarise(name: str, trials: list[dict]) -> dict:
    rows = [r for t in trials for r in t["rows"]]
    inside = [r["low"] - 1e-12 * abs(r["truth"]) <= r["truth"] <= r["high"] + 1e-12 * abs(
        r["truth"]) for r in rows]
    per_trial = []
    k = 0
    for t in trials:
        per_trial.append(all(inside[k:k + len(t["rows"])]))
        k += len(t["rows"])
    ident = [(r, ok) for r, ok in zip(rows, inside, strict=True) if r["identified"]]
    errs = [abs(r["estimate"] / r["truth"] - 1) for r, _ in ident if r["truth"] != 0]
    wrong_trials = set()
    k = 0
    for i, t in enumerate(trials):
        for r, ok in zip(t["rows"], inside[k:k + len(t["rows"])], strict=True):
            if r["identified"] and not ok and r["truth"] != 0 and abs(
                    r["estimate"] / r["truth"] - 1) > 0.2:
                wrong_trials.add(i)
        k += len(t["rows"])
    taus = [t["tau_in"] for t in trials if t["tau_in"] is not None]
    return {
        "trials": len(trials), "weights": len(rows),
        "coverage": float(np.mean(inside)), "simultaneous": float(np.mean(per_trial)),
        "identified": len(ident),
        "identified_median_error": float(np.median(errs)) if errs else None,
        "confident_wrong_trials": len(wrong_trials) / len(trials),
        "tau_coverage": float(np.mean(taus)) if taus else None,
        "explained": float(np.mean([t["explained"] for t in trials])),
        "saturation_share": float(np.mean([t["saturation"] for t in trials])),
        "wall_s_median": float(np.median([t["wall_s"] for t in trials])),
    }


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=20, help="trials per class (default 20)")
    ap.add_argument("--only", default=None, help="comma-separated class names")
    ap.add_argument("--no-mpc", action="store_true", help="skip the inverse MPC classes")
    ap.add_argument("--table", action="store_true",
                    help="print the Markdown table of the written results and exit")
    args = ap.parse_args(argv)
    if args.table:
        print(table(json.loads(RESULT.read_text())))
        return {}
    cases = [c for c in CASES if args.only is None or c.name in args.only.split(",")]
    out: dict = {"level": 0.95, "targets": {"coverage": 0.90, "identified_median_error": 0.02,
                                            "confident_wrong_trials": 0.02},
                 "classes": {}}
    for case in cases:
        start = time.perf_counter()
        trials = [trial(case, seed) for seed in range(args.trials)]
        summ = summarise(case.name, trials)
        summ["case"] = dataclasses.asdict(case)
        out["classes"][case.name] = summ
        print(f"{case.name:28s} coverage {summ['coverage']:.3f}  simultaneous "
              f"{summ['simultaneous']:.2f}  identified {summ['identified']:4d} (median error "
              f"{summ['identified_median_error'] or math.nan:.4f})  confident wrong "
              f"{summ['confident_wrong_trials']:.2f}  tau {summ['tau_coverage']}  explained "
              f"{summ['explained']:.2f}  ({time.perf_counter() - start:.0f} s)", flush=True)
    if not args.no_mpc and (ROOT / "bench" / "coverage_mpc.py").exists():
        sys.path.insert(0, str(ROOT / "bench"))
        import coverage_mpc

        for name, fn in (("mpc_plans_noise2", coverage_mpc.mpc_plan_trials),
                         ("mpc_closed_loop", getattr(coverage_mpc, "mpc_closed_loop_trials",
                                                     None))):
            if fn is None:
                continue
            rows = fn(args.trials, 0)
            trials = _group(rows)
            out["classes"][name] = summarise(name, trials)
            print(f"{name:28s} {json.dumps(out['classes'][name])}", flush=True)
    atomic_write(RESULT, lambda tmp: Path(tmp).write_text(dumps(out, indent=2) + "\n"))
    print(f"written {RESULT.relative_to(ROOT)}")
    return out


def _fmt(v, spec: str) -> str:
    return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, spec)


def table(results: dict) -> str:
    """The README's table of the classes: coverage, identified weights and their error."""
    head = ("| class | trials | weights | coverage | identified | median error of identified "
            "| confident wrong trials | tau coverage |\n|---|---|---|---|---|---|---|---|")
    lines = [head]
    for name, c in results["classes"].items():
        lines.append(
            f"| {name.replace('_', ' ')} | {c['trials']} | {c['weights']} | "
            f"{_fmt(c['coverage'], '.3f')} | {c['identified']} | "
            f"{_fmt(c.get('identified_median_error'), '.2%')} | "
            f"{_fmt(c.get('confident_wrong_trials'), '.0%')} | "
            f"{_fmt(c.get('tau_coverage'), '.2f')} |")
    return "\n".join(lines)


def _group(rows: list[dict]) -> list[dict]:
    """Per-weight rows of another bench (with a ``trial`` key) as trials."""
    trials: dict = {}
    for r in rows:
        trials.setdefault(r.get("trial", 0), []).append(r)
    return [{"rows": v, "tau_in": None, "explained": True, "wall_s": 0.0, "saturation": 0.0}
            for v in trials.values()]


if __name__ == "__main__":
    main()
