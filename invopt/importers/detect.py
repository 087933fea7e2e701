"""Format detection from content (magic bytes), not from the file name.

==========  =============================================================
format      signature
==========  =============================================================
parquet     ``PAR1`` at the start
lcm         sync word ``ED A1 DA 01`` at the start
rosbag      ``#ROSBAG V2.0`` (ROS 1); ``\\x89MCAP0\\r\\n`` (MCAP); ``SQLite format 3``
            (ROS 2 sqlite3); a folder holding ``metadata.yaml`` (ROS 2 bag)
hdf5        ``\\x89HDF\\r\\n\\x1a\\n`` at byte 0, 512, 1024 or 2048 (user block)
csv         UTF-8 text whose first line has a comma
==========  =============================================================
"""

from __future__ import annotations

from pathlib import Path

from invopt.errors import ImportFormatError

__all__ = ["SIGNATURES", "detect_format"]

SIGNATURES: tuple[tuple[bytes, str], ...] = (
    (b"PAR1", "parquet"),
    (b"\xed\xa1\xda\x01", "lcm"),
    (b"#ROSBAG V2.0", "rosbag"),
    (b"\x89MCAP0\r\n", "rosbag"),
    (b"SQLite format 3\x00", "rosbag"),
    (b"\x89HDF\r\n\x1a\n", "hdf5"),
)
_HDF5 = b"\x89HDF\r\n\x1a\n"


def detect_format(path: str | Path) -> str:
    """Name of the format of ``path`` (see the module table).

    Raises
    ------
    ImportFormatError
        If the file is empty or matches no signature.
    """
    path = Path(path)
    if path.is_dir():
        if (path / "metadata.yaml").exists():
            return "rosbag"
        raise ImportFormatError(
            f"{path} is a folder without metadata.yaml, so not a ROS 2 bag; pass a log file"
        )
    try:
        with open(path, "rb") as fh:
            head = fh.read(4096)
    except OSError as exc:
        raise ImportFormatError(f"cannot read {path}: {exc.strerror}") from exc
    if not head:
        raise ImportFormatError(f"{path} is empty; there is nothing to import")
    for magic, fmt in SIGNATURES:
        if head.startswith(magic):
            return fmt
    if any(head[off : off + 8] == _HDF5 for off in (512, 1024, 2048)):
        return "hdf5"
    try:
        first = head.decode("utf-8").splitlines()[0]
    except (UnicodeDecodeError, IndexError):
        first = ""
    if "," in first:
        return "csv"
    raise ImportFormatError(
        f"cannot tell the format of {path} from its content (first bytes {head[:8]!r}); "
        "pass --format csv|parquet|rosbag|lcm|hdf5"
    )
