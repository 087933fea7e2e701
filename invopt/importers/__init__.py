"""Importers of foreign log formats, and exporters for round trips.

Use :func:`import_log` (``invopt import``) and :func:`export_log`. Each format
has its own module, imported only when used (no heavy import happens here):

==========  =====================================================  =================
format      source                                                 module
==========  =====================================================  =================
csv         CSV with a column mapping                              ``tabular``
parquet     Parquet with a column mapping                          ``tabular``
rosbag      ROS 1 bags, ROS 2 bags (sqlite3 and MCAP)              ``rosbag``
lcm         MIT Cheetah-Software LCM event logs                    ``lcm``
hdf5        Minari, D4RL and Isaac Lab HDF5 datasets               ``hdf5``
==========  =====================================================  =================
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from invopt.log import Log

__all__ = ["FORMATS", "export_log", "import_log"]

FORMATS = ("csv", "parquet", "rosbag", "lcm", "hdf5")


def import_log(
    path: str | Path,
    format: str = "auto",
    mapping: str | Path | None = None,
    robot: str | None = None,
) -> Log:
    """Read a foreign log file into a validated :class:`~invopt.log.Log`.

    Parameters
    ----------
    path : path
        The file (a ROS 2 bag may also be its folder).
    format : {"auto", "csv", "parquet", "rosbag", "lcm", "hdf5"}
        ``auto`` detects the format from the content (magic bytes), not the extension.
    mapping : path, optional
        TOML mapping file (see :mod:`invopt.importers.mapping`).
    robot : str, optional
        Target robot (``go2``, ``go1``, ``a1``): joints are matched to its names
        and missing foot positions computed by its kinematics.

    Raises
    ------
    ImportFormatError
        On any fault of the file or the mapping; the message names the file, the
        fault and the fix.
    """
    from invopt.errors import ImportFormatError, UnknownNameError
    from invopt.importers.detect import detect_format
    from invopt.importers.mapping import load_mapping

    path = Path(path)
    if format != "auto" and format not in FORMATS:
        raise UnknownNameError("import format", format, ("auto", *FORMATS))
    if not path.exists():
        raise ImportFormatError(f"{path} does not exist; pass the path of a log file")
    if path.is_file() and path.stat().st_size == 0:
        raise ImportFormatError(f"{path} is empty; there is nothing to import")
    fmt = detect_format(path) if format == "auto" else format
    system = _system_mapping(mapping)
    if system is not None:  # a plain state/input table: no robot, no feet
        from invopt.importers.system_table import read_system_table

        if fmt not in ("csv", "parquet"):
            raise ImportFormatError(f"a state/input mapping ([fields] x, u) reads CSV or "
                                    f"Parquet tables; {path} is {fmt}")
        return read_system_table(path, fmt, system, Path(mapping))
    spec = load_mapping(mapping)
    try:
        return _READERS[fmt](path, fmt, spec, robot)
    except ImportFormatError:
        raise
    except (MemoryError, RecursionError) as exc:
        raise ImportFormatError(
            f"{path}: the {fmt} file declares impossible sizes ({type(exc).__name__}); "
            "it is corrupt: re-export or re-record it"
        ) from exc


def _system_mapping(mapping: str | Path | None) -> dict | None:
    """The parsed mapping when it describes a state/input table, else None (the
    ordinary mapping loader then reads and checks it)."""
    import tomllib

    from invopt.importers.system_table import is_system_mapping

    if mapping is None:
        return None
    try:
        data = tomllib.loads(Path(mapping).read_text())
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return None  # load_mapping gives the error
    return data if is_system_mapping(data) else None


def export_log(log: Log, path: str | Path, format: str, **options) -> Path:
    """Write ``log`` in a foreign format (atomically); return the path.

    ``options`` are passed to the format's writer (e.g. ``mapping`` for csv and
    parquet, ``storage`` for rosbag, ``layout`` for hdf5).
    """
    from invopt.errors import UnknownNameError

    if format not in FORMATS:
        raise UnknownNameError("export format", format, FORMATS)
    return _writer(format)(log, Path(path), **options)


def _read_tabular(path, fmt, mapping, robot):
    from invopt.importers.tabular import read_tabular

    return read_tabular(path, fmt, mapping, robot)


def _read_rosbag(path, fmt, mapping, robot):
    from invopt.importers.rosbag import read_rosbag

    return read_rosbag(path, mapping, robot)


def _read_lcm(path, fmt, mapping, robot):
    from invopt.importers.lcm import read_lcm

    return read_lcm(path, mapping, robot)


def _read_hdf5(path, fmt, mapping, robot):
    from invopt.importers.hdf5 import read_hdf5

    return read_hdf5(path, mapping, robot)


_READERS = {
    "csv": _read_tabular,
    "parquet": _read_tabular,
    "rosbag": _read_rosbag,
    "lcm": _read_lcm,
    "hdf5": _read_hdf5,
}


def _writer(fmt: str):
    if fmt in ("csv", "parquet"):
        from invopt.importers.tabular import write_tabular

        return lambda log, path, **kw: write_tabular(log, path, fmt, **kw)
    if fmt == "rosbag":
        from invopt.importers.rosbag_writer import write_rosbag

        return write_rosbag
    if fmt == "lcm":
        from invopt.importers.lcm import write_lcm

        return write_lcm
    from invopt.importers.hdf5 import write_hdf5

    return write_hdf5
