"""Streamed import (``invopt import`` of CSV and Parquet) equals the in-memory import."""

from __future__ import annotations

import pytest

from invopt.errors import ImportFormatError
from invopt.importers import export_log, import_log, import_to_parquet
from invopt.log import Log


@pytest.mark.parametrize("fmt", ["csv", "parquet"])
def test_streamed_import_equals_the_in_memory_import(trot, tmp_path, fmt):
    mapping = tmp_path / "m.toml"
    mapping.write_text("[fields.q]\ntemplate = 'pos_{joint}'\nunit = 'deg'\n"
                       "[fields.base_quat]\ncolumns = ['qx', 'qy', 'qz', 'qw']\n"
                       "order = 'xyzw'\n")
    from invopt.importers.mapping import load_mapping

    src = export_log(trot, tmp_path / f"x.{fmt}", fmt, mapping=load_mapping(mapping))
    whole = import_log(src, mapping=mapping).write(tmp_path / "whole.parquet")
    rows, meta = import_to_parquet(src, tmp_path / "streamed.parquet", mapping=mapping,
                                   batch_size=37)
    a, b = Log.read(whole), Log.read(tmp_path / "streamed.parquet")
    assert rows == len(trot) == len(b) and meta == b.meta
    assert a.meta == b.meta and a.frame.equals(b.frame)


def test_time_must_increase_across_batches(trot, tmp_path):
    src = export_log(trot, tmp_path / "x.csv", "csv")
    lines = src.read_text().splitlines()
    lines[41], lines[40] = lines[40], lines[41]  # rows 39 and 40: across the batch boundary
    src.write_text("\n".join(lines) + "\n")
    with pytest.raises(ImportFormatError, match=r"'t' is not strictly increasing at row 40"):
        import_to_parquet(src, tmp_path / "o.parquet", batch_size=40)
    assert not (tmp_path / "o.parquet").exists() and not list(tmp_path.glob(".o.parquet*"))
