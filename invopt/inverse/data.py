"""From a log to the inverse LQR's statistics: the reduction, blocks, saturation.

:func:`read_blocks` streams a log (a :class:`~invopt.log.Log` or a Parquet path)
through the model's reduction (:class:`~invopt.models.SRBModel`,
:class:`~invopt.models.JointModel`, or a plain linear system of
:class:`~invopt.linear_system.SystemModel`) into per-block statistics
(:mod:`invopt.blocks`). For constant-B models a first pass finds forces on a
limit (:mod:`invopt.saturation`); those samples are then left out of the blocks.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from invopt.errors import ShapeError, UnknownNameError

__all__ = ["MODELS", "read_blocks", "reduction"]

MODELS = ("srb", "joint", "linear")


def _source(log) -> tuple[Any, Any]:
    from invopt.log import Log, read_meta

    if isinstance(log, Log):
        return log.meta, log.frame
    if isinstance(log, str | Path):
        return read_meta(log), log
    raise ShapeError(f"expected a Log or a Parquet path, found {type(log).__name__}")


def reduction(kind: str, meta, source, pin_model=None, system=None, batch_size: int = 8192):
    """The reduced model of ``kind`` for a log (``system``: a SystemModel for
    ``"linear"``)."""
    from invopt.models import SRBModel

    if kind == "srb":
        return SRBModel.from_meta(meta)
    if kind == "joint":
        return _joint_model(meta, source, pin_model, batch_size)
    if kind == "linear":
        if system is None:
            raise ShapeError(
                "model='linear' needs system (an invopt.linear_system.SystemModel: A, B and "
                "the state and input columns); e.g. SystemModel.read('system.toml')"
            )
        system.check_log(meta)
        return system
    raise UnknownNameError("model", str(kind), MODELS)


def _joint_model(meta, source, pin_model, batch_size: int):
    from invopt.log import iter_batches
    from invopt.models import JointModel

    if pin_model is None:
        raise ShapeError("model='joint' needs pin_model (a pinocchio.Model of the robot)")
    cols = [f"q.{j}" for j in meta.joint_names]
    first = (
        source.head(batch_size)
        if hasattr(source, "head")
        else next(iter_batches(source, columns=cols, batch_size=batch_size))
    )
    q0 = first[cols].to_numpy(float).mean(0)
    return JointModel.from_pinocchio(pin_model, q0, meta.joint_names)


def read_blocks(log, kind: str, pin_model=None, system=None, batch_size: int = 8192,
                saturation: bool = True):
    """Meta, reduction, per-block statistics and detected force limits of a log."""
    from invopt.models import SRBModel
    from invopt.saturation import detect
    from invopt.streaming import force_extremes, stream_blocks

    meta, source = _source(log)
    red = reduction(kind, meta, source, pin_model, system, batch_size)
    limits = None
    if saturation and not isinstance(red, SRBModel):
        limits = detect(force_extremes(source, red, batch_size))
    blocked = stream_blocks(source, red, batch_size, limits=limits)
    return meta, red, blocked, limits


def residual_covariance(stats, K_ls: np.ndarray) -> np.ndarray:
    """Force residual covariance of the free affine regression (dof-corrected)."""
    n = stats.n
    Szz, SzF = stats.zz, stats.S[: n + 1, n + 1 :]
    beta = np.linalg.lstsq(Szz, SzF, rcond=1e-12)[0]
    SFF = stats.S[n + 1 :, n + 1 :]
    R = SFF - SzF.T @ beta
    return 0.5 * (R + R.T) / max(stats.count - n - 1, 1.0)
