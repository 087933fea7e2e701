"""Sufficient statistics: direct sums as oracles, additivity, streaming, excitation errors."""

import numpy as np
import pytest

from invopt.errors import InfeasibleFitError, LogSchemaError, ShapeError
from invopt.excitation import excitation_check
from invopt.models import SRBModel
from invopt.stats import AffineStats, SRBStats
from invopt.streaming import stream
from invopt.testing.synthetic import go2_srb_log


def test_affine_regression_matches_lstsq_and_adds_up():
    rng = np.random.default_rng(0)
    x = rng.standard_normal((500, 5))
    F = x @ rng.standard_normal((5, 3)) + 1.5 + 0.1 * rng.standard_normal((500, 3))
    s = AffineStats.from_arrays(x, F)
    K, k, ssr = s.regress()
    Z = np.hstack([x, np.ones((500, 1))])
    beta, res, *_ = np.linalg.lstsq(Z, F, rcond=None)
    assert np.allclose(-K.T, beta[:5]) and np.allclose(k, beta[5])
    assert ssr == pytest.approx(res.sum(), rel=1e-9)
    assert s.ssr(K) == pytest.approx(ssr, rel=1e-9)
    both = AffineStats.from_arrays(x[:200], F[:200]) + AffineStats.from_arrays(x[200:], F[200:])
    assert np.allclose(both.S, s.S) and both.count == 500
    with pytest.raises(ShapeError, match="expected statistics of"):
        s + AffineStats.zeros(4, 3)
    with pytest.raises(ShapeError, match=r"found \(10, 5\) and \(10, 2\)"):
        s.update(x[:10], F[:10, :2])


def test_srb_statistics_equal_direct_sums():
    log, _ = go2_srb_log(300, seed=2, gait="trot")
    srb = SRBModel.from_meta(log.meta)
    st = stream(log.frame, srb, batch_size=64)
    s = srb.samples(log.frame)
    z = np.hstack([s.e, np.ones((300, 1))])
    R = sum(
        np.kron(np.outer(z[i], z[i]), sum(np.outer(r, r) for r in s.rho[i])) for i in range(300)
    )
    assert np.allclose(st.R(), R, rtol=1e-10, atol=1e-8)
    S_a, q_a = st.axis_normal()
    J = SRBModel.J_axes()
    for a in (0, 2):
        rows = [np.kron(z[i], J[a] @ s.rho[i, f]) for i in range(300) for f in range(4)]
        Fa = s.F[:, :, a].ravel()
        Phi = np.array(rows)
        assert np.allclose(S_a[a], Phi.T @ Phi, rtol=1e-9, atol=1e-7)
        assert np.allclose(q_a[a], Phi.T @ Fa, rtol=1e-9, atol=1e-7)
    halves = stream(log.frame.iloc[:100], srb) + stream(log.frame.iloc[100:], srb)
    assert np.allclose(halves.core, st.core) and np.allclose(halves.W, st.W)
    assert halves.count == 300


def test_stream_from_parquet_equals_frame(tmp_path):
    log, _ = go2_srb_log(500, seed=3)
    path = log.write(tmp_path / "log.parquet")
    srb = SRBModel.from_meta(log.meta)
    a = stream(path, srb, batch_size=128)
    b = stream(log.frame, srb)
    assert np.allclose(a.core, b.core) and np.allclose(a.FF, b.FF) and a.count == 500


def test_stream_refuses_non_finite_values():
    log, _ = go2_srb_log(50, seed=3)
    log.frame.loc[7, "grf.FR.z"] = np.nan
    with pytest.raises(LogSchemaError, match=r"'grf.FR.z' has a non-finite value at row 7"):
        stream(log.frame, SRBModel.from_meta(log.meta))


def test_excitation_errors_name_the_states():
    rng = np.random.default_rng(1)
    x = rng.standard_normal((400, 3))
    x[:, 1] = 2.0  # constant
    s = AffineStats.from_arrays(x, rng.standard_normal((400, 1)))
    with pytest.raises(
        InfeasibleFitError, match=r"does not excite the states b: they are constant"
    ):
        excitation_check(s.zz, s.count, ("a", "b", "c"))
    x[:, 1] = x[:, 0] * 3.0  # moves only together with a
    s = AffineStats.from_arrays(x, rng.standard_normal((400, 1)))
    with pytest.raises(InfeasibleFitError, match=r"rank 2 of 3"):
        excitation_check(s.zz, s.count, ("a", "b", "c"))
    with pytest.raises(InfeasibleFitError, match="fewer than the 5 needed"):
        excitation_check(s.zz, 3, ("a", "b", "c"))


def test_never_in_contact_foot_is_reported():
    st = SRBStats.zeros()
    st.n_stance[:] = [10, 0, 10, 10]
    with pytest.raises(InfeasibleFitError, match=r"feet \[1\] are never in contact"):
        st.nominal()


def test_arrow_values_are_converted_exactly_without_pandas():
    import subprocess
    import sys

    import pyarrow as pa

    from invopt.streaming import _float_values

    base = pa.array(np.arange(10.0))
    assert np.array_equal(_float_values(base.slice(3, 4)), [3.0, 4.0, 5.0, 6.0])  # offset
    assert np.array_equal(_float_values(pa.array([True, False, True])), [1.0, 0.0, 1.0])
    assert np.array_equal(_float_values(pa.array([1, -2], pa.int32())), [1.0, -2.0])
    assert np.isnan(_float_values(pa.array([1.0, None]))[1])
    # the streaming fit of a Parquet log needs neither pandas nor a pandas conversion
    code = (
        "import sys; from invopt.testing.synthetic import go2_srb_log; from invopt.models import "
        "SRBModel; from invopt.streaming import stream; log, _ = go2_srb_log(300, seed=1); "
        "p = log.write(sys.argv[1]); m = SRBModel.from_meta(log.meta); "
        "[sys.modules.pop(k) for k in list(sys.modules) if k.split('.')[0] == 'pandas']; "
        "s = stream(p, m); print(s.count, 'pandas' in sys.modules)"
    )
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        out = subprocess.run([sys.executable, "-c", code, f"{d}/log.parquet"],
                             capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["300.0", "False"]


def test_parquet_null_is_refused_with_the_column(tmp_path):
    import pyarrow as pa
    import pyarrow.parquet as pq

    log, _ = go2_srb_log(50, seed=3)
    path = log.write(tmp_path / "log.parquet")
    table = pq.read_table(path)
    i = table.schema.get_field_index("grf.FL.y")
    values = table.column(i).to_pylist()
    values[9] = None
    bad = tmp_path / "null.parquet"
    pq.write_table(table.set_column(i, "grf.FL.y", pa.array(values, pa.float64())), bad)
    with pytest.raises(LogSchemaError, match=r"'grf.FL.y' has a non-finite value at row 9"):
        stream(bad, SRBModel.from_meta(log.meta))
