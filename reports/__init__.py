"""HTML and Rerun reports and console tables.

Every renderer takes a :class:`reports.data.ReportData` (plain, validated data) and
nothing else from the analysis:

- :func:`reports.html.write_html` (``report.html``: one self-contained page),
- :func:`reports.rerun.write_recording` (``recording.rrd``: robot, forces, plots; it
  also takes the :class:`invopt.log.Log` that animates the robot),
- :func:`reports.console.render_console` (the verdict table ``invopt score`` prints).

:mod:`reports.series` builds the force and tracking traces from a log, and
:func:`reports.data.provenance_from_log` the provenance. Submodules are imported
on demand (none of them is imported here), so the CLI stays fast.
"""

__all__: list[str] = []
