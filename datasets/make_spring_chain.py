"""Write ``datasets/spring_mass_chain/``: a linear system with no robot anywhere.

Six masses in a chain between two walls (springs 4 N/m, dampers 0.1 N s/m, masses
1-2 kg), 12 states (positions ``q0..q5``, velocities ``v0..v5``) and 4 force inputs on
masses 0, 2, 3 and 5. The controller is the discounted LQR (tau = 0.8 s) of diagonal
weights log-uniform over two decades; the log is 60 s at 100 Hz of its closed loop
with process noise, and the logged forces carry 5 % noise. Files:

* ``chain.csv``: columns ``time``, ``q0..q5``, ``v0..v5``, ``f0..f3``;
* ``mapping.toml``: the state/input mapping for ``invopt import``;
* ``system.toml``: ``A``, ``B``, names and units for ``invopt fit --model linear``;
* ``truth.toml``: the weights and tau the controller was built from (normalised as
  ``invopt fit`` reports them: mean force weight 1).

Run ``python datasets/make_spring_chain.py`` to regenerate (deterministic).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent / "spring_mass_chain"
N_MASS, INPUTS, TAU, DT, SECONDS = 6, (0, 2, 3, 5), 0.8, 0.01, 60.0


def system() -> tuple[np.ndarray, np.ndarray]:
    """A (12, 12) and B (12, 4) of the chain."""
    k, c = 4.0, 0.1
    mass = np.linspace(1.0, 2.0, N_MASS)
    Ks = np.zeros((N_MASS, N_MASS))
    for i in range(N_MASS):
        Ks[i, i] = 2 * k
        if i + 1 < N_MASS:
            Ks[i, i + 1] = Ks[i + 1, i] = -k
    n = 2 * N_MASS
    A = np.zeros((n, n))
    A[:N_MASS, N_MASS:] = np.eye(N_MASS)
    A[N_MASS:, :N_MASS] = -Ks / mass[:, None]
    A[N_MASS:, N_MASS:] = -c * np.eye(N_MASS) / mass[:, None]
    B = np.zeros((n, len(INPUTS)))
    for j, i in enumerate(INPUTS):
        B[N_MASS + i, j] = 1.0 / mass[i]
    return A, B


def main() -> None:
    import tomli_w
    from scipy.linalg import expm

    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from invopt.lqr import care

    rng = np.random.default_rng(2026)
    A, B = system()
    n, m = B.shape
    q = 10 ** rng.uniform(-1, 1, n)
    r = 10 ** rng.uniform(-0.5, 0.5, m)
    _, K = care(A, B, np.diag(q), np.diag(r), TAU)
    steps = int(SECONDS / DT)
    Ad = expm((A - B @ K) * DT)
    x = np.zeros((steps, n))
    for t in range(1, steps):
        x[t] = Ad @ x[t - 1] + 0.5 * np.sqrt(DT) * rng.standard_normal(n)
    u = -x @ K.T
    u += 0.05 * u.std(0) * rng.standard_normal(u.shape)
    states = [f"q{i}" for i in range(N_MASS)] + [f"v{i}" for i in range(N_MASS)]
    inputs = [f"f{j}" for j in range(m)]
    ROOT.mkdir(exist_ok=True)
    with open(ROOT / "chain.csv", "w") as fh:
        fh.write(",".join(["time", *states, *inputs]) + "\n")
        for t in range(steps):
            row = [t * DT, *x[t], *u[t]]
            fh.write(",".join(f"{v:.10g}" for v in row) + "\n")
    (ROOT / "mapping.toml").write_text(
        'name = "spring-mass chain"\ncontroller = "discounted LQR"\n\n[fields]\nt = "time"\n'
        f"x = {states}\nu = {inputs}\n".replace("'", '"'))
    units = ["m"] * N_MASS + ["m/s"] * N_MASS
    with open(ROOT / "system.toml", "wb") as fh:
        tomli_w.dump({"name": "spring-mass chain", "A": A.tolist(), "B": B.tolist(),
                      "states": states, "inputs": inputs, "state_units": units,
                      "input_units": ["N"] * m}, fh)
    w = np.concatenate([q, r]) / r.mean()
    with open(ROOT / "truth.toml", "wb") as fh:
        tomli_w.dump({"tau": TAU, "weights": {f"x.{s}": float(v) for s, v in
                                              zip(states, w[:n], strict=True)}
                      | {f"u.{i}": float(v) for i, v in zip(inputs, w[n:], strict=True)}},
                     fh)
    print(f"written {ROOT}")


if __name__ == "__main__":
    main()
