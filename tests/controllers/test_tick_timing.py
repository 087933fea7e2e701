"""The efficiency entry measures the controller's own compute: thread CPU time per tick,
Numba compilation excluded, p99 over all ticks and over solve ticks, machine and load
stated (the figures a loaded machine cannot inflate by making the thread wait)."""

from __future__ import annotations

import time

import numpy as np
import pytest

from controllers.joint_pd import JointPositionController
from controllers.sim import SimConfig, Simulator


class _Waiting(JointPositionController):
    """Joint PD that also waits 4 ms per tick without computing (as when the thread
    waits for a core on a loaded machine), and compiles a kernel at tick 10."""

    def step(self, state):
        cmd = super().step(state)
        time.sleep(0.004)
        if abs(state.t - 0.02) < 1e-9:
            from numba import njit

            njit(lambda x: x * 2.0 + 1.0)(float(state.t))  # compiled now, in this tick
        return cmd


def test_cpu_time_excludes_waiting_and_compilation_is_flagged(go2):
    from controllers.experiments.scoring_report import _efficiency
    from controllers.joint_pd import JointPDConfig

    ctrl = _Waiting(go2, JointPDConfig.for_robot(go2))
    log = Simulator(go2, SimConfig(duration=0.4, initial="crouch")).run(ctrl).log
    wall, cpu = log.frame["sim.compute_time"].to_numpy(), log.frame["sim.compute_cpu_time"]
    jit = log.frame["sim.jit"].to_numpy()
    assert (wall >= 0.004).all()  # the wait is wall time ...
    normal = np.delete(cpu.to_numpy(), 10)
    assert np.median(normal) < 0.002  # ... not CPU time
    assert jit[10] == 1.0 and jit.sum() == 1.0  # the compiling tick, flagged
    assert cpu.iloc[10] > 10 * np.median(normal)  # it did cost
    entry = _efficiency(log)
    assert entry.value == pytest.approx(np.percentile(normal, 99) * 500, abs=1e-3)
    assert entry.passed is True  # 4 ms of waiting per tick does not fail a 2 ms period
    assert "thread CPU time" in entry.method and "1 ticks with Numba compilation excluded" \
        in entry.method
    machine = log.meta.extra["machine"]
    assert machine["cpus"] >= 1 and len(machine["load_average"]) == 3
    assert f"({machine['cpus']} CPUs), load average" in entry.method


def test_entry_reports_p99_over_all_ticks_and_solve_ticks():
    from invopt.efficiency import efficiency_entry

    n = 1000
    cpu = np.full(n, 1e-4)
    solve = np.zeros(n)
    solve[::13] = 1.0
    cpu[::13] = 1.5e-3  # the MPC's solve ticks cost more
    jit = np.zeros(n)
    jit[0], cpu[0] = 1.0, 5.0  # a compile: excluded
    wall = cpu * 3
    e = efficiency_entry(wall, 500.0, cpu_time=cpu, jit=jit, solve=solve,
                         machine={"cpu": "Test CPU", "cpus": 8, "load_average": [7.5, 3, 1]})
    kept = cpu[1:]
    assert e.value == pytest.approx(np.percentile(kept, 99) * 500, abs=1e-4)
    assert e.unit == "x period (p99)" and e.passed is True
    assert "1.5 ms over the 76 solve ticks" in e.method and "over all 999 ticks" in e.method
    assert "on Test CPU (8 CPUs), load average 7.5 (1 min)" in e.method
    assert "wall time p99 4.5 ms" in e.method
