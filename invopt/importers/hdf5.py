"""HDF5 datasets (``h5py``): Minari, D4RL and Isaac Lab demo layouts (reader and writer).

Layouts (``[hdf5] layout``; ``auto`` decides from the groups present):

minari
    ``episode_<k>/observations`` (N+1 rows), ``episode_<k>/actions`` (N rows), ...
d4rl
    root ``observations``, ``actions``, ``terminals``, ``timeouts``; episode ``k`` is
    the ``k``-th run of rows ending at a terminal or timeout.
isaaclab
    ``data/demo_<k>/`` with ``actions``, ``obs/<key>`` and
    ``states/articulation/robot/{root_pose, root_velocity, joint_position, joint_velocity}``
    (root pose: position then quaternion w-x-y-z; root velocity: linear then angular, world).

Each Log field is read from ``fields.<name>.dataset`` (relative to the episode
group; for d4rl the root) from column ``start`` on, for as many columns as the
field has. Without a mapping, :data:`DEFAULT_FIELDS` applies: for minari and
d4rl the observation vector is :data:`OBS_LAYOUT` and the action is ``tau``.
Time comes from ``fields.t`` (default ``infos/time``, isaaclab ``obs/time``) or,
when absent, :math:`t_k = k \\cdot dt` with ``[hdf5] dt``. Joint names come from
``[joints] names``, else the ``joint_names`` attribute of the ``q`` dataset, else
the robot's canonical names.
"""

from __future__ import annotations

import dataclasses
import itertools
import re
from pathlib import Path

import numpy as np

from invopt.errors import ImportFormatError
from invopt.importers.assemble import Raw, build_log, embedded_meta
from invopt.importers.mapping import FieldSpec, ImportMapping
from invopt.importers.robots import canonical_joints
from invopt.io import atomic_write
from invopt.log import FIELDS, Log

__all__ = ["DEFAULT_FIELDS", "LAYOUTS", "OBS_LAYOUT", "read_hdf5", "write_hdf5"]

LAYOUTS = ("minari", "d4rl", "isaaclab")
OBS_LAYOUT = (("base_pos", 3), ("base_quat", 4), ("base_lin_vel", 3), ("base_ang_vel", 3),
              ("q", 12), ("dq", 12), ("foot_pos", 12), ("contact", 4), ("grf", 12))  # fmt: skip
_ROBOT = "states/articulation/robot/"


def _obs_specs() -> dict[str, FieldSpec]:
    out, start = {}, 0
    for name, width in OBS_LAYOUT:
        out[name] = FieldSpec(dataset="observations", start=start)
        start += width
    return out


DEFAULT_FIELDS: dict[str, dict[str, FieldSpec]] = {
    "minari": {**_obs_specs(), "tau": FieldSpec(dataset="actions"),
               "t": FieldSpec(dataset="infos/time")},
    "d4rl": {**_obs_specs(), "tau": FieldSpec(dataset="actions"),
             "t": FieldSpec(dataset="infos/time")},
    "isaaclab": {
        "base_pos": FieldSpec(dataset=_ROBOT + "root_pose"),
        "base_quat": FieldSpec(dataset=_ROBOT + "root_pose", start=3),
        "base_lin_vel": FieldSpec(dataset=_ROBOT + "root_velocity"),
        "base_ang_vel": FieldSpec(dataset=_ROBOT + "root_velocity", start=3),
        "q": FieldSpec(dataset=_ROBOT + "joint_position"),
        "dq": FieldSpec(dataset=_ROBOT + "joint_velocity"),
        "tau": FieldSpec(dataset="obs/applied_torque"),
        "foot_pos": FieldSpec(dataset="obs/foot_pos"),
        "contact": FieldSpec(dataset="obs/contact"),
        "grf": FieldSpec(dataset="obs/contact_force_cmd"),
        "t": FieldSpec(dataset="obs/time"),
    },
}  # fmt: skip


def _width(field: str, n_joints: int) -> int:
    kind, axes = FIELDS[field]
    return {"scalar": 1, "base": len(axes), "joint": n_joints}.get(kind, 4 * max(len(axes), 1))


def _layout(path: Path, h5, wanted: str) -> str:
    if wanted != "auto":
        return wanted
    if "data" in h5 and any(k.startswith("demo") for k in h5["data"]):
        return "isaaclab"
    if any(re.fullmatch(r"episode_\d+", k) for k in h5):
        return "minari"
    if "observations" in h5:
        return "d4rl"
    raise ImportFormatError(
        f"{path}: HDF5 layout not recognised (top-level keys: {sorted(h5)[:10]}); expected "
        "Minari episode_<k> groups, D4RL observations/actions, or Isaac Lab data/demo_<k>; "
        "set [hdf5] layout and the field datasets in the mapping file"
    )


def _episode(path: Path, h5, layout: str, episode: str | None):
    """(group, row slice) of the chosen episode."""
    if layout == "d4rl":
        ends = np.zeros(0, dtype=bool)
        for key in ("terminals", "timeouts"):
            if key in h5:
                flags = np.asarray(h5[key][()], dtype=bool).ravel()
                ends = flags if ends.size == 0 else ends[: len(flags)] | flags[: len(ends)]
        stops = np.flatnonzero(ends) + 1 if ends.size else np.zeros(0, dtype=int)
        bounds = np.concatenate([[0], stops, [len(h5["observations"])]])
        runs = [(a, b) for a, b in itertools.pairwise(bounds) if b > a]
        k = int(episode or 0)
        if not runs or not 0 <= k < len(runs):
            raise ImportFormatError(
                f"{path}: the D4RL file has {len(runs)} episodes, episode {k} was asked; "
                "set [hdf5] episode to one of them"
            )
        return h5, slice(int(runs[k][0]), int(runs[k][1]))
    root = h5["data"] if layout == "isaaclab" else h5
    prefix = "demo_" if layout == "isaaclab" else "episode_"
    names = sorted((k for k in root if k.startswith(prefix)), key=lambda k: int(k[len(prefix):])
                   if k[len(prefix):].isdigit() else -1)  # fmt: skip
    name = episode if episode is not None else (names[0] if names else None)
    if name is None or name not in root:
        raise ImportFormatError(
            f"{path}: no {layout} episode {name!r} (episodes: {names[:10]}); set [hdf5] episode"
        )
    return root[name], slice(None)


def read_hdf5(path: str | Path, mapping: ImportMapping, robot: str | None = None) -> Log:
    """Import an HDF5 dataset (see the module docstring).

    The file is read in a child process (:func:`invopt.importers.guard.run_guarded`)
    limited to ``[hdf5] timeout`` seconds: libhdf5 can loop for ever on a
    corrupt file.
    """
    from invopt.importers.guard import run_guarded

    path = Path(path)
    raw = run_guarded(_read_file, (path, mapping, robot), path, "HDF5", mapping.hdf5.timeout)
    return build_log(raw, mapping, robot)


def _read_file(path: Path, mapping: ImportMapping, robot: str | None) -> Raw:
    import h5py

    with h5py.File(path, "r") as h5:
        return _read(path, h5, mapping, robot)


def _read(path: Path, h5, mapping: ImportMapping, robot: str | None) -> Raw:
    layout = _layout(path, h5, mapping.hdf5.layout)
    group, rows = _episode(path, h5, layout, mapping.hdf5.episode)
    specs = dict(DEFAULT_FIELDS[layout])
    given = {f.name: getattr(mapping.fields, f.name) for f in dataclasses.fields(mapping.fields)}
    specs.update({k: v for k, v in given.items() if v is not None})
    q_ds = group.get(specs["q"].dataset) if specs["q"].dataset else None
    names = mapping.joints.names or (
        tuple(str(n) for n in q_ds.attrs["joint_names"])
        if q_ds is not None and "joint_names" in q_ds.attrs
        else canonical_joints(robot or mapping.robot or "go2")
    )
    fields: dict[str, np.ndarray] = {}
    body: set[str] = set()
    for field, spec in specs.items():
        if not spec.dataset:  # "" in the mapping: the source has no such field
            continue
        if spec.dataset not in group:
            if given.get(field) is not None or field in ("q", "base_pos"):
                raise ImportFormatError(
                    f"{path}: dataset {spec.dataset!r} of field {field!r} is missing in "
                    f"{group.name}; fix fields.{field}.dataset in the mapping file"
                )
            continue
        fields[field] = _column_block(path, group[spec.dataset], rows, field, spec, len(names))
        if spec.frame == "body":
            body.add(field)
    n = min(len(v) for v in fields.values())
    if max(len(v) for v in fields.values()) > n + 1:
        raise ImportFormatError(
            f"{path}: datasets of {group.name} have different lengths "
            f"({ {k: len(v) for k, v in fields.items()} }); they must be equal (observations "
            "may have one extra row)"
        )
    fields = {k: v[:n] for k, v in fields.items()}
    if "t" in fields:
        t = fields.pop("t")
    elif mapping.hdf5.dt:
        t = np.arange(n) * mapping.hdf5.dt
    else:
        raise ImportFormatError(
            f"{path}: no time dataset ({specs['t'].dataset!r}) in {group.name}; set [hdf5] dt "
            "(the control period, s) or map fields.t"
        )
    extra = {"layout": layout, "group": group.name}
    meta = h5.attrs.get("invopt_meta")
    meta = meta.decode("utf-8", "replace") if isinstance(meta, bytes) else meta
    return Raw(path, "hdf5", t, fields, tuple(names), body, "grf" in fields, extra,
               meta_json=meta if isinstance(meta, str) else None)  # fmt: skip


def _column_block(path, ds, rows, field, spec: FieldSpec, n_joints: int) -> np.ndarray:
    width = _width(field, n_joints)
    if ds.dtype.kind not in "biuf":
        raise ImportFormatError(
            f"{path}: dataset {ds.name} holds {ds.dtype} values; field {field!r} needs numbers; "
            f"map fields.{field}.dataset to a numeric dataset"
        )
    if ds.ndim not in (1, 2) or (ds.ndim == 1 and width != 1):
        raise ImportFormatError(
            f"{path}: dataset {ds.name} has shape {ds.shape}; field {field!r} needs 2-D rows"
        )
    data = np.asarray(ds[rows])
    data = data.reshape(len(data), -1)
    if data.shape[1] < spec.start + width:
        raise ImportFormatError(
            f"{path}: dataset {ds.name} has {data.shape[1]} columns; field {field!r} needs "
            f"columns {spec.start}..{spec.start + width - 1}; fix fields.{field}.start"
        )
    block = data[:, spec.start : spec.start + width]
    if field == "contact":
        return block > 0.5
    with np.errstate(invalid="ignore", over="ignore"):  # corrupt values: caught as non-finite
        block = block.astype(np.float64) * spec.factor
    if field == "base_quat" and spec.order == "xyzw":
        block = block[:, [3, 0, 1, 2]]
    kind, axes = FIELDS[field]
    if kind == "scalar":
        return block[:, 0]
    return block.reshape(len(block), 4, len(axes)) if kind == "foot" and axes else block


def write_hdf5(log: Log, path: str | Path, layout: str = "minari", dtype=None) -> Path:
    """Export ``log`` in ``layout`` with :data:`DEFAULT_FIELDS` (atomically).

    ``dtype`` defaults to float64 for minari and float32 for d4rl and isaaclab,
    as those tools store them.
    """
    import h5py

    if layout not in LAYOUTS:
        raise ImportFormatError(f"unknown HDF5 layout {layout!r}; use one of {LAYOUTS}")
    path = Path(path)
    dtype = np.dtype(dtype or (np.float64 if layout == "minari" else np.float32))
    columns: dict[str, list[tuple[int, np.ndarray]]] = {}
    for field, spec in DEFAULT_FIELDS[layout].items():
        arr = log.t if field == "t" else log.field(field).reshape(len(log), -1)
        columns.setdefault(spec.dataset, []).append((spec.start, arr.reshape(len(log), -1)))
    grp_name = {"minari": "episode_0", "d4rl": "", "isaaclab": "data/demo_0"}[layout]

    def write(tmp: str) -> None:
        with h5py.File(tmp, "w") as h5:
            h5.attrs["invopt_meta"] = embedded_meta(log)
            group = h5.require_group(grp_name) if grp_name else h5
            for name, parts in columns.items():
                data = np.concatenate([a for _, a in sorted(parts, key=lambda p: p[0])], axis=1)
                if name == "observations" and layout == "minari":
                    data = np.concatenate([data, data[-1:]])  # N+1 observations
                is_time = name == DEFAULT_FIELDS[layout]["t"].dataset  # time stays float64
                ds = group.create_dataset(name, data=data if is_time else data.astype(dtype))
                if name in ("observations", _ROBOT + "joint_position"):
                    ds.attrs["joint_names"] = list(log.meta.joint_names)
            if layout == "d4rl":
                ends = np.zeros(len(log), dtype=bool)
                ends[-1] = True
                h5["terminals"], h5["timeouts"] = np.zeros(len(log), dtype=bool), ends
                h5["rewards"] = np.zeros(len(log), dtype=np.float32)
            elif layout == "minari":
                h5.attrs["total_episodes"], h5.attrs["total_steps"] = 1, len(log)
                group["rewards"] = np.zeros(len(log))
                group["terminations"] = np.zeros(len(log), dtype=bool)
                group["truncations"] = np.zeros(len(log), dtype=bool)
            else:
                h5["data"].attrs["total"] = len(log)
                group.attrs["num_samples"] = len(log)

    atomic_write(path, write)
    return path
