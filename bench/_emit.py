"""The output tail shared by the bench scripts that write a summary: the Markdown on stdout,
then the summary as JSON and the Markdown to the files named by ``--json`` / ``--md``."""

from __future__ import annotations

import json

__all__ = ["add_output_options", "emit"]


def add_output_options(ap, *, json_help: str = "write the summary as JSON here",
                       md_help: str = "write the Markdown table here") -> None:
    """Add ``--json PATH`` and ``--md PATH`` to the argparse parser ``ap``."""
    ap.add_argument("--json", help=json_help)
    ap.add_argument("--md", help=md_help)


def emit(summary: dict, md: str, *, json_path: str | None = None, md_path: str | None = None) -> None:
    """Print ``md``; write ``summary`` (JSON, indented) and ``md`` where the paths are given."""
    print(md)
    if json_path:
        with open(json_path, "w", encoding="utf-8") as fh:
            json.dump(summary, fh, indent=1)
    if md_path:
        with open(md_path, "w", encoding="utf-8") as fh:
            fh.write(md)
