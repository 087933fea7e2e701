"""Any linear system for the inverse LQR: :math:`\\dot x = A x + B u` from a file.

A system file is TOML (or ``.npz`` with the same keys as arrays)::

    name = "spring-mass chain"
    A = [[0.0, 1.0], [-4.0, -0.1]]      # (n, n)
    B = [[0.0], [1.0]]                  # (n, m)
    T = [[1.0, 0.0], [0.0, 1.0]]        # optional (n, n): reported coordinates z = T x
    states = ["q1", "v1"]               # n names: the log's x.<name> columns
    inputs = ["f1"]                     # m names: the log's u.<name> columns
    state_units = ["m", "m/s"]          # optional
    input_units = ["N"]                 # optional

The log is a *system log* (:attr:`invopt.log.LogMeta.state_names`): columns ``t``,
``x.<state>`` and ``u.<input>``, made by ``invopt import`` from a plain table with a
mapping ``[fields] x = [...]`` and ``u = [...]`` (see datasets/README.md).
:class:`SystemModel` reads such logs for :class:`~invopt.inverse.InverseLQR`
(``model="linear"``): the regression is of :math:`u = -K x + k`.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np

from invopt.errors import ConfigError

__all__ = ["SystemModel"]

MAX_STATES = 2000


def _matrix(data: dict[str, Any], key: str, shape: tuple[int, int] | None, path) -> np.ndarray:
    if key not in data:
        raise ConfigError(f"{path}: the system has no {key!r}; give {key} as a list of rows",
                          key=key)
    try:
        M = np.array(data[key], dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"{path}: {key} must be a matrix of numbers (a list of equal-length "
                          f"rows), found {type(data[key]).__name__}", key=key) from None
    if M.ndim != 2:
        raise ConfigError(f"{path}: {key} must be a matrix (list of rows), found an array of "
                          f"{M.ndim} dimensions", key=key)
    if shape is not None and M.shape != shape:
        raise ConfigError(f"{path}: expected {shape} for {key}, found {M.shape}", key=key)
    if not np.all(np.isfinite(M)):
        raise ConfigError(f"{path}: {key} has non-finite entries (NaN or Inf); give finite "
                          "numbers", key=key)
    return M


def _names(data: dict[str, Any], key: str, count: int, path) -> tuple[str, ...]:
    values = data.get(key)
    if values is None:
        raise ConfigError(f"{path}: the system has no {key!r}; give {count} names", key=key)
    if isinstance(values, np.ndarray):
        values = values.tolist()
    if not isinstance(values, list | tuple) or not all(isinstance(v, str) for v in values):
        raise ConfigError(f"{path}: {key} must be a list of strings", key=key)
    if len(values) != count:
        raise ConfigError(f"{path}: expected {count} names in {key} (one per "
                          f"{'row of A' if key == 'states' else 'column of B'}), found "
                          f"{len(values)}", key=key)
    if len(set(values)) != len(values):
        raise ConfigError(f"{path}: {key} has duplicate names", key=key)
    bad = [v for v in values if not v or not v.replace("_", "").replace("-", "").isalnum()]
    if bad:
        raise ConfigError(f"{path}: {key} names must be letters, digits, '_' or '-', found "
                          f"{bad[0]!r}", key=key)
    return tuple(values)


@dataclasses.dataclass(frozen=True, eq=False)
class SystemModel:
    """A linear system, its names and units (see the module docstring)."""

    A: np.ndarray
    B: np.ndarray
    T: np.ndarray
    states: tuple[str, ...]
    inputs: tuple[str, ...]
    state_units: tuple[str, ...] = ()
    input_units: tuple[str, ...] = ()
    name: str = "linear system"

    @classmethod
    def read(cls, path: str | Path) -> SystemModel:
        """Read a TOML or ``.npz`` system file.

        Raises
        ------
        ConfigError
            On a missing file, wrong shapes (A not square, B rows not matching A),
            non-finite entries, or a names count that does not match.
        """
        path = Path(path)
        if not path.is_file():
            raise ConfigError(f"no system file {path}; give a TOML or .npz file with A, B, "
                              "states and inputs", key="system")
        data = _load(path)
        return cls.from_dict(data, path)

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: Any = "system") -> SystemModel:
        """A system from a mapping of the file's keys."""
        A = _matrix(data, "A", None, source)
        if A.shape[0] != A.shape[1]:
            raise ConfigError(f"{source}: A must be square (n, n), found {A.shape}", key="A")
        n = A.shape[0]
        if not 1 <= n <= MAX_STATES:
            raise ConfigError(f"{source}: expected 1 to {MAX_STATES} states, found {n}", key="A")
        B = _matrix(data, "B", None, source)
        if B.shape[0] != n:
            raise ConfigError(f"{source}: expected B with {n} rows (one per state), found "
                              f"{B.shape}", key="B")
        T = _matrix(data, "T", (n, n), source) if "T" in data else np.eye(n)
        if abs(np.linalg.det(T)) < 1e-300 or np.linalg.cond(T) > 1e12:
            raise ConfigError(f"{source}: T must be invertible (reported coordinates z = T x)",
                              key="T")
        states = _names(data, "states", n, source)
        inputs = _names(data, "inputs", B.shape[1], source)
        su = tuple(data.get("state_units", ())) or ()
        iu = tuple(data.get("input_units", ())) or ()
        if (su and len(su) != n) or (iu and len(iu) != B.shape[1]):
            raise ConfigError(f"{source}: state_units / input_units must have one unit per "
                              "state / input", key="state_units")
        name = str(data.get("name", "linear system"))
        return cls(A, B, T, states, inputs, tuple(map(str, su)), tuple(map(str, iu)), name)

    # -- what the fit needs ----------------------------------------------------------
    def dimensions(self) -> tuple[int, int]:
        return len(self.states), len(self.inputs)

    def columns(self) -> list[str]:
        """Log columns the model reads."""
        return [f"x.{s}" for s in self.states] + [f"u.{i}" for i in self.inputs]

    def samples(self, frame) -> tuple[np.ndarray, np.ndarray]:
        """States (N, n) and inputs (N, m) of a batch of log rows."""
        from invopt.models.base import _Block

        blk = _Block(frame, self.columns())
        x = blk([f"x.{s}" for s in self.states]).T
        u = blk([f"u.{i}" for i in self.inputs]).T
        return np.ascontiguousarray(x), np.ascontiguousarray(u)

    def linearise(self):
        """The :class:`~invopt.models.LinearModel` of the fit (``name="linear"``)."""
        from invopt.models import LinearModel

        return LinearModel(self.A, self.B, self.T, tuple(f"x.{s}" for s in self.states),
                           tuple(f"u.{i}" for i in self.inputs), name="linear")

    def check_log(self, meta) -> None:
        """Refuse a log whose states or inputs are not this system's."""
        from invopt.errors import LogSchemaError

        if not meta.is_system:
            raise LogSchemaError(
                "model='linear' reads a system log (columns x.<state>, u.<input>); this log "
                "is a robot log: import the table with a [fields] x/u mapping",
                column="state_names")
        missing = [s for s in self.states if s not in meta.state_names] + [
            i for i in self.inputs if i not in meta.input_names]
        if missing:
            raise LogSchemaError(
                f"the log has no state or input {missing[0]!r} of the system (it has states "
                f"{list(meta.state_names)} and inputs {list(meta.input_names)})",
                column=missing[0])


def _load(path: Path) -> dict[str, Any]:
    if path.suffix == ".npz":
        try:
            with np.load(path, allow_pickle=False) as z:
                return {k: z[k] for k in z.files}
        except (OSError, ValueError) as exc:
            raise ConfigError(f"{path}: not a readable .npz file ({exc})", key="system") from None
    import tomllib

    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: not valid TOML ({exc})", key="system") from None
