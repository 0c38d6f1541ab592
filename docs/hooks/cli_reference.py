"""MkDocs hook: the command-line reference page is generated from mcquad's own argparse parser.

``docs/cli.md`` holds the marker ``<!-- mcquad-cli-reference -->``; at build time it is replaced
by one section per command with the command's ``--help`` output, so the page shows exactly what
``mcquad COMMAND --help`` prints for the code being documented.
"""

from __future__ import annotations

import argparse
import os

MARKER = "<!-- mcquad-cli-reference -->"


def cli_reference() -> str:
    """Markdown: ``mcquad --help``, then each command's ``--help``, in the parser's order."""
    from mcquad.cli import build_parser

    before = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = "90"  # argparse wraps to the terminal's width: here, the page's code width
    try:
        parser = build_parser()
        sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        parts = ["## mcquad", "", "```text", parser.format_help().rstrip(), "```", ""]
        for name, p in sub.choices.items():
            parts += [f"## mcquad {name}", "", "```text", p.format_help().rstrip(), "```", ""]
    finally:
        if before is None:
            os.environ.pop("COLUMNS")
        else:
            os.environ["COLUMNS"] = before
    return "\n".join(parts)


def on_page_markdown(markdown, page, config, files):
    if MARKER in markdown:
        return markdown.replace(MARKER, cli_reference())
    return markdown
