"""MIT Cheetah-Software LCM event logs, decoded without the ``lcm`` package.

Event-log layout (``lcm-logger``), all integers big-endian; per event::

    uint32 sync = 0xEDA1DA01 | int64 event number | int64 timestamp (us)
    int32 channel length | int32 data length | channel (UTF-8) | data

Each message's data begin with the type's 64-bit fingerprint, then the fields in
declaration order, big-endian. The fingerprint is re-derived from the type
definitions shipped in ``msgs/lcm`` (LCM's hash): with
:math:`h(v, c) = ((v \\ll 8) \\oplus (v \\gg_{a} 55)) + c` on signed 64-bit integers
and strings hashed as their length then their bytes, the base hash is
:math:`v_0 = \\mathtt{0x12345678}` folded over each member's name, primitive type
name, number of dimensions and each dimension's mode and size; the fingerprint is
the base hash rotated left by one bit (these types nest no other type).

Channels used: ``leg_control_data`` (``leg_control_data_lcmt``: q, qd, tau_est per
leg FR, FL, HR, HL and joint ab/ad, hip, knee), ``state_estimator``
(``state_estimator_lcmt``: p, vWorld, omegaWorld, quat w-x-y-z) and, where
present, ``wbc_lcm_data`` (``wbc_test_data_t``: contact_est, Fr_des as the
commanded ground-reaction forces, world foot_pos). The time base is the event
timestamps of ``leg_control_data``; the others are aligned onto it.
"""

from __future__ import annotations

import dataclasses
import functools
import re
import struct
from pathlib import Path

import numpy as np

from invopt.errors import ImportFormatError
from invopt.importers.align import align, common_span
from invopt.importers.assemble import Raw, build_log, embedded_meta
from invopt.importers.mapping import ImportMapping
from invopt.importers.robots import canonical_joints
from invopt.io import atomic_write
from invopt.log import Log
from invopt.rotations import quat_to_rot, rpy_from_quat

__all__ = [
    "META_CHANNEL",
    "SYNC",
    "LcmType",
    "fingerprint",
    "load_type",
    "parse_lcm",
    "read_events",
    "read_lcm",
    "write_lcm",
]

SYNC = 0xEDA1DA01
META_CHANNEL = "invopt_meta"  # struct invopt_meta_t { string json; }: embedded metadata
_HEADER = struct.Struct(">Iqqii")
_PRIMITIVES = {
    "int8_t": ">i1", "int16_t": ">i2", "int32_t": ">i4", "int64_t": ">i8",
    "float": ">f4", "double": ">f8", "byte": ">u1", "boolean": ">i1",
}  # fmt: skip
_MEMBER = re.compile(r"^\s*(\w+)\s+(\w+)\s*((?:\[\s*\w+\s*\])*)\s*$")


@dataclasses.dataclass(frozen=True)
class LcmType:
    """A fixed-size LCM struct: name, members ``(name, type, dims)``, fingerprint, dtype."""

    name: str
    members: tuple[tuple[str, str, tuple[int, ...]], ...]
    fingerprint: int

    @property
    def dtype(self) -> np.dtype:
        """Big-endian record dtype of one encoded message (fingerprint first)."""
        return np.dtype(
            [("_fingerprint", ">u8")]
            + [(n, _PRIMITIVES[t], d) if d else (n, _PRIMITIVES[t]) for n, t, d in self.members]
        )


def _hash_update(v: int, c: int) -> int:
    v = ((v << 8) ^ (v >> 55)) + c
    return ((v + (1 << 63)) % (1 << 64)) - (1 << 63)  # wrap to signed 64 bits


def _hash_string(v: int, s: str) -> int:
    v = _hash_update(v, len(s))
    for ch in s.encode():
        v = _hash_update(v, ch)
    return v


def fingerprint(members, nested: bool = False) -> int:
    """LCM fingerprint of a struct of primitive members ``(name, type, dims)``.

    ``dims`` entries are ints (constant sizes) or strings naming a length member
    (variable sizes). Returns the rotated hash as an unsigned 64-bit integer; with
    ``nested=True`` the un-rotated base hash.
    """
    v = 0x12345678
    for name, typ, dims in members:
        v = _hash_string(v, name)
        if typ in _PRIMITIVES or typ == "string":
            v = _hash_string(v, typ)
        v = _hash_update(v, len(dims))
        for d in dims:
            v = _hash_update(v, 1 if isinstance(d, str) else 0)
            v = _hash_string(v, str(d))
    h = v & 0xFFFFFFFFFFFFFFFF
    return h if nested else ((h << 1) & 0xFFFFFFFFFFFFFFFF) + (h >> 63)


def parse_lcm(text: str) -> LcmType:
    """Parse one ``struct name { type member[dims]; ... }`` with fixed-size primitive members."""
    text = re.sub(r"//[^\n]*|/\*.*?\*/", "", text, flags=re.S)
    m = re.search(r"struct\s+(\w+)\s*\{(.*)\}", text, flags=re.S)
    if m is None:
        raise ImportFormatError("LCM type definition has no 'struct NAME { ... }'")
    members = []
    for decl in filter(str.strip, m.group(2).split(";")):
        mm = _MEMBER.match(decl)
        if mm is None or mm.group(1) not in _PRIMITIVES:
            raise ImportFormatError(f"LCM type {m.group(1)}: unsupported member {decl.strip()!r}")
        dims = tuple(int(d) for d in re.findall(r"\[\s*(\w+)\s*\]", mm.group(3)))
        members.append((mm.group(2), mm.group(1), dims))
    return LcmType(m.group(1), tuple(members), fingerprint(members))


@functools.cache
def load_type(name: str) -> LcmType:
    """The shipped LCM type ``name`` (``msgs/lcm/<name>.lcm``)."""
    from importlib.resources import files

    return parse_lcm((files("invopt.importers") / "msgs" / "lcm" / f"{name}.lcm").read_text())


def read_events(path: Path) -> dict[str, tuple[np.ndarray, list[bytes]]]:
    """Channel -> (timestamps in us, payloads) of an LCM event log.

    Raises
    ------
    ImportFormatError
        On an empty file, a missing sync word, an impossible length or a truncated event.
    """
    buf = path.read_bytes()
    if not buf:
        raise ImportFormatError(f"{path}: the file is empty; expected an LCM event log")
    out: dict[str, tuple[list[int], list[bytes]]] = {}
    pos = 0
    while pos < len(buf):
        if len(buf) - pos < _HEADER.size:
            raise _truncated(path, pos)
        sync, _, utime, nchan, ndata = _HEADER.unpack_from(buf, pos)
        if sync != SYNC:
            what = "is not an LCM event log" if pos == 0 else "is corrupt"
            raise ImportFormatError(
                f"{path} {what}: expected the sync word 0xEDA1DA01 at byte {pos}, found "
                f"0x{sync:08X}; record it with lcm-logger or re-export it"
            )
        if not 0 < nchan < 256 or ndata < 0:
            raise ImportFormatError(
                f"{path}: event at byte {pos} declares channel length {nchan} and data length "
                f"{ndata}; the file is corrupt, re-record or re-export it"
            )
        end = pos + _HEADER.size + nchan + ndata
        if end > len(buf):
            raise _truncated(path, pos)
        start = pos + _HEADER.size
        try:
            chan = buf[start : start + nchan].decode()
        except UnicodeDecodeError:
            raise ImportFormatError(
                f"{path}: the event at byte {pos} has a corrupt channel name; re-export the log"
            ) from None
        times, payloads = out.setdefault(chan, ([], []))
        times.append(utime)
        payloads.append(buf[start + nchan : end])
        pos = end
    return {c: (np.asarray(t, dtype=np.int64), p) for c, (t, p) in out.items()}


def _truncated(path: Path, pos: int) -> ImportFormatError:
    return ImportFormatError(
        f"{path}: truncated LCM log, the event at byte {pos} is incomplete; re-copy the file, "
        f"or cut it to its complete events (truncate -s {pos})"
    )


def _decode(path: Path, chan: str, payloads: list[bytes], typ: LcmType) -> np.ndarray:
    size = typ.dtype.itemsize
    wrong = [len(p) for p in payloads if len(p) != size]
    fps = {int.from_bytes(p[:8], "big") for p in payloads if len(p) >= 8}
    if fps - {typ.fingerprint} or wrong:
        found = ", ".join(f"0x{f:016x}" for f in sorted(fps - {typ.fingerprint})) or "none"
        raise ImportFormatError(
            f"{path}: channel {chan!r} does not carry {typ.name} (fingerprint 0x"
            f"{typ.fingerprint:016x}, {size} bytes); found fingerprints {found}"
            + (f" and messages of {wrong[0]} bytes" if wrong else "")
            + "; map the right channel in the [lcm] section of the mapping file"
        )
    return np.frombuffer(b"".join(payloads), dtype=typ.dtype)


def read_lcm(path: str | Path, mapping: ImportMapping, robot: str | None = None) -> Log:
    """Import a Cheetah-Software LCM event log (see the module docstring)."""
    path, ch = Path(path), mapping.lcm
    events = read_events(path)
    for need in (ch.leg_control_data, ch.state_estimator):
        if need not in events:
            raise ImportFormatError(
                f"{path}: the LCM log has no channel {need!r} (channels: "
                f"{', '.join(sorted(events))}); set [lcm] channels in the mapping file"
            )
    leg_t, leg_p = events[ch.leg_control_data]
    leg = _decode(path, ch.leg_control_data, leg_p, load_type("leg_control_data_lcmt"))
    se_t, se_p = events[ch.state_estimator]
    se = _decode(path, ch.state_estimator, se_p, load_type("state_estimator_lcmt"))
    streams = {"se": (se_t, se)}
    if ch.wbc and ch.wbc in events:
        wbc_t, wbc_p = events[ch.wbc]
        streams["wbc"] = (wbc_t, _decode(path, ch.wbc, wbc_p, load_type("wbc_test_data_t")))
    t0 = int(leg_t[0])
    sec = {k: (v[0] - t0) * 1e-6 for k, v in streams.items()}
    t = (leg_t - t0) * 1e-6
    mask = common_span(t, list(sec.values()), mapping.align, path)
    t, leg = t[mask], leg[mask]

    def get(key: str, name: str, quaternion: bool = False) -> np.ndarray:
        values = streams[key][1][name].astype(np.float64)
        return align(t, sec[key], values, mapping.align, quaternion)

    fields = {
        "q": leg["q"].astype(np.float64), "dq": leg["qd"].astype(np.float64),
        "tau": leg["tau_est"].astype(np.float64), "base_pos": get("se", "p"),
        "base_lin_vel": get("se", "vWorld"), "base_ang_vel": get("se", "omegaWorld"),
        "base_quat": get("se", "quat", quaternion=True),
    }  # fmt: skip
    if "wbc" in streams:
        fields["grf"] = get("wbc", "Fr_des").reshape(-1, 4, 3)
        fields["foot_pos"] = get("wbc", "foot_pos").reshape(-1, 4, 3)
        fields["contact"] = get("wbc", "contact_est") > 0.5
    joints = mapping.joints.names or canonical_joints(robot or mapping.robot or "go2")
    raw = Raw(path, "lcm", t, fields, tuple(joints), commands_grf="wbc" in streams,
              extra={"t0_us": t0, "channels": sorted(events)},
              meta_json=_meta_text(events.get(META_CHANNEL)))  # fmt: skip
    return build_log(raw, mapping, robot)


def write_lcm(log: Log, path: str | Path, wbc: bool = True, t0_us: int = 0) -> Path:
    """Export ``log`` as a Cheetah-Software LCM event log (atomically).

    Per tick, events on ``leg_control_data``, ``state_estimator`` and (``wbc``)
    ``wbc_lcm_data``, stamped ``t0_us + round(t * 1e6)``. ``p`` of the leg data is
    the foot position relative to the base in the base frame (not the hip frame).
    """
    path, n = Path(path), len(log)
    if len(log.meta.joint_names) != 12:
        raise ImportFormatError(
            f"LCM export needs 12 joints (leg_control_data_lcmt), the log has "
            f"{len(log.meta.joint_names)}; export another format"
        )
    rot = quat_to_rot(log.field("base_quat"))
    body = lambda v: np.einsum("nji,nj->ni", rot, v)  # noqa: E731  R^T v
    rel = log.field("foot_pos") - log.field("base_pos")[:, None, :]
    records = {
        "leg_control_data": ("leg_control_data_lcmt", {
            "q": log.field("q"), "qd": log.field("dq"), "tau_est": log.field("tau"),
            "p": np.einsum("nji,nfj->nfi", rot, rel).reshape(n, 12)}),
        "state_estimator": ("state_estimator_lcmt", {
            "p": log.field("base_pos"), "vWorld": log.field("base_lin_vel"),
            "vBody": body(log.field("base_lin_vel")), "rpy": rpy_from_quat(log.field("base_quat")),
            "omegaWorld": log.field("base_ang_vel"), "omegaBody": body(log.field("base_ang_vel")),
            "quat": log.field("base_quat")}),
    }  # fmt: skip
    if wbc:
        grf = log.field("grf").reshape(n, 12)
        records["wbc_lcm_data"] = ("wbc_test_data_t", {
            "contact_est": log.field("contact").astype(np.int32), "Fr_des": grf, "Fr": grf,
            "foot_pos": log.field("foot_pos").reshape(n, 12), "body_pos": log.field("base_pos"),
            "body_vel": log.field("base_lin_vel"), "body_ori": log.field("base_quat"),
            "body_ang_vel": body(log.field("base_ang_vel"))})  # fmt: skip
    encoded = {}
    for chan, (tname, values) in records.items():
        typ = load_type(tname)
        arr = np.zeros(n, dtype=typ.dtype)
        arr["_fingerprint"] = typ.fingerprint
        for k, v in values.items():
            arr[k] = v
        encoded[chan] = arr.tobytes()
    stamps = t0_us + np.round(log.t * 1e6).astype(np.int64)
    meta = _meta_message(embedded_meta(log))
    chunks = [_HEADER.pack(SYNC, 0, int(stamps[0]) if n else t0_us, len(META_CHANNEL), len(meta)),
              META_CHANNEL.encode(), meta]  # fmt: skip
    num = 1
    for i in range(n):
        for chan, data in encoded.items():
            size = len(data) // n
            chunks += [_HEADER.pack(SYNC, num, int(stamps[i]), len(chan), size), chan.encode(),
                       data[i * size : (i + 1) * size]]  # fmt: skip
            num += 1
    blob = b"".join(chunks)
    atomic_write(path, lambda tmp: Path(tmp).write_bytes(blob))
    return path


_META_FP = fingerprint([("json", "string", ())])


def _meta_text(event) -> str | None:
    """Text of the first ``invopt_meta_t`` message (None when absent or malformed)."""
    if event is None:
        return None
    data = event[1][0]
    if len(data) < 13 or int.from_bytes(data[:8], "big") != _META_FP:
        return None
    size = int.from_bytes(data[8:12], "big")
    return data[12 : 12 + size - 1].decode("utf-8", "replace") if size == len(data) - 12 else None


def _meta_message(text: str) -> bytes:
    raw = text.encode() + b"\0"
    return _META_FP.to_bytes(8, "big") + len(raw).to_bytes(4, "big") + raw
