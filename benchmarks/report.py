"""Print a benchmark's report as JSON and write it where ``--json`` asked."""

from __future__ import annotations

import json


def emit_report(report: dict, json_path=None) -> dict:
    """Print ``report`` as indented JSON; also write it to ``json_path`` (a ``Path``) unless ``None``."""
    text = json.dumps(report, indent=1)
    print(text)
    if json_path is not None:
        json_path.write_text(text)
    return report
