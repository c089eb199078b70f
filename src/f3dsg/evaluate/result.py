"""What every measured result is (as evo's ``Result``): typed fields for code, ``str()`` for a person,
``as_dict()`` for JSON."""

from __future__ import annotations

import dataclasses

from f3dsg.scene import json_ready


def markdown_table(header: list[str], rows) -> list[str]:
    """The lines of a Markdown table: the ``header`` cells, the rule under them and a line per row of cells."""
    return [
        "| " + " | ".join(header) + " |",
        "|---" * len(header) + "|",
        *("| " + " | ".join(cells) + " |" for cells in rows),
    ]


class Result:
    """Base of the benchmark, tuning and centroid-error dataclasses; subclasses write ``__str__``."""

    def as_dict(self) -> dict:
        """The fields as plain JSON-ready data (nested dataclasses as dicts, non-finite floats as text)."""
        return json_ready(dataclasses.asdict(self))
