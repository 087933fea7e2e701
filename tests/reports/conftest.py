"""Fixtures of the report tests: a synthetic trotting log and the ReportData of it.

The log is built kinematically (no simulator): the base moves forward at
0.5 m/s at 0.30 m height, the legs swing in a trot (diagonal pairs FR+HL and
FL+HR alternating every 0.25 s), and stance feet carry half the weight each.
"""

from __future__ import annotations

import numpy as np
import pytest

from invopt.log import Log, LogMeta
from reports.data import Provenance, ReportData, ScoreEntry, Trace, Weight

FEET = ("FR", "FL", "HR", "HL")
LEGS = ("FR", "FL", "RR", "RL")  # URDF leg names, same order as FEET
JOINTS = tuple(f"{leg}_{j}_joint" for leg in LEGS for j in ("hip", "thigh", "calf"))
MASS = 15.0
EVIL = "<script>alert(1)</script>"
HIP_B = np.array([[0.19, -0.14, 0.0], [0.19, 0.14, 0.0], [-0.19, -0.14, 0.0], [-0.19, 0.14, 0.0]])


def make_trot_log(duration: float = 2.0, hz: float = 500.0, controller: str = "mpc") -> Log:
    """A kinematic trot: consistent base motion, joint angles, contacts and forces."""
    n = round(duration * hz)
    t = np.arange(n) / hz
    phase = (t / 0.5) % 1.0
    pair_a = phase < 0.5  # FR + HL in stance
    contact = np.stack([pair_a, ~pair_a, ~pair_a, pair_a], axis=1)
    yaw = 0.1 * np.sin(2 * np.pi * 0.5 * t)
    quat = np.stack([np.cos(yaw / 2), 0 * t, 0 * t, np.sin(yaw / 2)], axis=1)
    base_pos = np.stack([0.5 * t, 0 * t, 0.30 + 0.005 * np.sin(4 * np.pi * t / 0.5)], axis=1)
    q = np.zeros((n, 12))
    swing = np.sin(2 * np.pi * phase)
    for leg in range(4):
        sign = 1.0 if contact[0, leg] else -1.0
        q[:, 3 * leg] = 0.0
        q[:, 3 * leg + 1] = 0.8 + 0.25 * sign * swing
        q[:, 3 * leg + 2] = -1.5 + 0.3 * np.maximum(-sign * swing, 0)
    foot_pos = base_pos[:, None, :] + HIP_B[None] - np.array([0, 0, 0.30])
    foot_pos[..., 2] += np.where(contact, 0.0, 0.06 * np.abs(swing)[:, None])
    grf = np.zeros((n, 4, 3))
    grf[..., 2] = np.where(contact, MASS * 9.81 / 2, 0.0)
    grf[..., 0] = np.where(contact, 3.0 * np.cos(2 * np.pi * phase)[:, None], 0.0)
    vel = np.gradient(base_pos, t, axis=0)
    meta = LogMeta(
        robot="go2", joint_names=JOINTS, feet=FEET, controller=controller, control_hz=hz,
        seed=0, mass=MASS, commands_grf=True,
    )
    fields = {
        "t": t, "base_pos": base_pos, "base_quat": quat, "base_lin_vel": vel,
        "base_ang_vel": np.zeros((n, 3)), "q": q, "dq": np.gradient(q, t, axis=0),
        "tau": np.zeros((n, 12)), "foot_pos": foot_pos, "contact": contact, "grf": grf,
        "cmd_vel": np.tile([0.5, 0.0, 0.0], (n, 1)),
    }
    return Log.from_arrays(meta, fields)


def make_report_data(log: Log, controller: str = "mpc") -> ReportData:
    """ReportData of ``log`` with known weights and a 'reproduced' force 5 % off."""
    t = log.t
    grf = log.field("grf")
    rng = np.random.default_rng(1)
    forces = tuple(
        Trace.pair(f"{foot} f_z", "N", t, grf[:, i, 2],
                   0.95 * grf[:, i, 2] + rng.normal(0, 1.0, len(t)))
        for i, foot in enumerate(log.meta.feet)
    )
    vx = log.field("base_lin_vel")[:, 0] + rng.normal(0, 0.03, len(t))
    tracking = (
        Trace.pair("forward velocity", "m/s", t, log.field("cmd_vel")[:, 0], vx,
                   labels=("commanded", "measured")),
        Trace("height", "m", t, (("commanded", np.full(len(t), 0.30)),
                                 ("measured", log.field("base_pos")[:, 2]))),
    )
    weights = (
        Weight("height", 1.0, 0.8, 1.3),
        Weight("forward velocity", 0.3, 0.2, 0.45),
        Weight("yaw", 0.8, 0.6, 1.1),
        Weight("roll", 0.05, 0.0, float("inf"), identified=False),
        Weight("force", 1e-3, 5e-4, 2e-3, group="force"),
    )
    scorecard = (
        ScoreEntry("stability", 1.0, "", "survival rate over 8 seeded pushes of 40 N", True),
        ScoreEntry("long-term evaluation", 0.42, "s", "fitted discount time constant tau"),
        ScoreEntry("adaptability", None, "", "not measured: no terrains yet"),
        ScoreEntry("simplicity", 0.91, "", "r2 of stance forces; 4 of 5 weights identified",
                   True),
        ScoreEntry("efficiency", 0.12, "ms", "median MPC solve per tick vs 2 ms period", True),
        ScoreEntry("optimality", 0.31, "", "relative return gap to the Q-gradient controller",
                   False),
    )
    return ReportData(
        title=f"What {controller} optimises",
        controller=controller,
        model="single rigid body",
        reward_class="diagonal H_X, H_F; tau fitted",
        verdict=("Regulates height and yaw; forward velocity weight 0.3 of height's; "
                 "force cost small.", "Does not appear to care about roll."),
        weights=weights,
        normalisation="height weight = 1",
        tau=0.42,
        r2=0.91,
        scorecard=scorecard,
        forces=forces,
        tracking=tracking,
        provenance=Provenance(metadata={"robot": "go2", "controller": controller},
                              versions={"invopt": "0.1.0", "numpy": np.__version__}),
    )


@pytest.fixture(scope="session")
def trot_log() -> Log:
    """A 2 s kinematic trot at 500 Hz."""
    return make_trot_log()


@pytest.fixture(scope="session")
def example_report_data(trot_log: Log) -> ReportData:
    """ReportData of the trot log, controller named 'mpc'."""
    return make_report_data(trot_log)


@pytest.fixture(scope="session")
def evil_report_data(trot_log: Log) -> ReportData:
    """ReportData whose controller name (and a weight term) are a script tag."""
    import dataclasses

    data = make_report_data(trot_log, controller=EVIL)
    return dataclasses.replace(data, weights=(*data.weights, Weight(EVIL, 0.2, 0.1, 0.3)))


CHROMIUM = "/usr/bin/chromium"
INSTALL_HINT = (
    "install it with `apt-get update && apt-get install -y chromium` (Debian package) and "
    "`pip install playwright` (never `playwright install`: it downloads), or deselect the "
    "browser tests explicitly with `-m 'not browser'`"
)


def chromium_or_fail(path: str | None = None) -> str:
    """Path of the headless Chromium, or fail the test saying how to install it.

    The path is ``$INVOPT_CHROMIUM`` or ``/usr/bin/chromium``. Missing Chromium or
    Playwright is a failure, never a skip: the browser tests are part of the suite.
    """
    import os
    import shutil

    path = path or os.environ.get("INVOPT_CHROMIUM", CHROMIUM)
    if not (os.path.isfile(path) and os.access(path, os.X_OK)) and not shutil.which(path):
        pytest.fail(f"headless Chromium not found at {path}; {INSTALL_HINT}", pytrace=False)
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        pytest.fail(f"Playwright for Python is not installed; {INSTALL_HINT}", pytrace=False)
    return path
