"""Every Python code block of the documentation site runs, and prints what the page shows.

Blocks of one page run in order in one namespace, in a temporary working directory. A comment
on the line before a block changes what happens to it:

- ``<!-- docs-test: skip REASON -->``: shown but not run, because it is expensive (a full
  reproduction, a cluster, minutes of simulation) or needs what a test cannot have; REASON says
  which. ``test_skipped_blocks_say_why`` lists them and requires a reason for each.
- ``<!-- docs-test: requires MODULE -->``: run only where MODULE imports (an optional extra);
  skipped with that reason elsewhere.

A block directly followed by ``<!-- docs-test: output -->`` and a ``text`` block must print
exactly that text. ``python tests/test_docs.py [PAGE.md ...]`` runs the pages and writes what
each such block prints into its ``text`` block (then review the diff).
"""

from __future__ import annotations

import contextlib
import io
import re
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"

FENCE = re.compile(r"^```(\w*)[^\n]*\n(.*?)^```\s*$", re.S | re.M)
MARK = re.compile(r"<!-- docs-test: (skip|requires|output)\s*(.*?)\s*-->\s*$")


@dataclass
class Block:
    page: str
    line: int
    code: str
    skip: str | None = None
    requires: str | None = None
    output: str | None = None
    output_span: tuple[int, int] | None = None  # where the output block's text sits in the page


def page_blocks(path: Path) -> list[Block]:
    """The Python blocks of one page, with their markers and expected outputs."""
    text = path.read_text()
    fences = list(FENCE.finditer(text))
    out = []
    for k, m in enumerate(fences):
        if m.group(1) != "python":
            continue
        before = text[: m.start()].rstrip("\n").rsplit("\n", 1)[-1]
        b = Block(str(path.relative_to(ROOT)), text.count("\n", 0, m.start()) + 1, m.group(2))
        mark = MARK.search(before)
        if mark and mark[1] == "skip":
            b.skip = mark[2]
        elif mark and mark[1] == "requires":
            b.requires = mark[2]
        if k + 1 < len(fences):
            between = text[m.end(): fences[k + 1].start()]
            if between.strip() == "<!-- docs-test: output -->" and fences[k + 1].group(1) == "text":
                b.output, b.output_span = fences[k + 1].group(2), fences[k + 1].span(2)
        out.append(b)
    return out


PAGES = sorted(p for p in DOCS.rglob("*.md") if any(True for _ in page_blocks(p)))


def test_the_docs_have_code_to_run():
    assert len(PAGES) >= 6, PAGES
    run = [b for p in PAGES for b in page_blocks(p) if b.skip is None]
    assert len(run) >= 9


def test_skipped_blocks_say_why():
    for p in PAGES:
        for b in page_blocks(p):
            if b.skip is not None:
                assert len(b.skip.split()) >= 3, f"{b.page}:{b.line}: a skipped block says why it is not run"


def run_page(page: Path, check: bool = True) -> list[tuple[Block, str]]:
    """Run a page's blocks in order in one namespace; ``[(block, what it printed)]``."""
    ns: dict = {"__name__": "__docs__"}
    printed = []
    for b in page_blocks(page):
        if b.skip is not None:
            continue
        if b.requires:
            pytest.importorskip(b.requires, reason=f"{b.page}:{b.line} needs {b.requires} (an optional extra)")
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf):
            exec(compile(b.code, f"{b.page}:{b.line}", "exec"), ns)
        if check and b.output is not None:
            assert buf.getvalue() == b.output, f"{b.page}:{b.line} printed\n{buf.getvalue()}"
        printed.append((b, buf.getvalue()))
    return printed


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(DOCS)))
def test_page_code_runs_and_prints_what_the_page_shows(page, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MCQUAD_DATA_DIR", str(tmp_path / "data"))
    run_page(page)


def write_outputs(pages) -> None:
    """Run ``pages`` and write each output block's text from what its code printed."""
    import os
    import tempfile

    for page in pages:
        page = Path(page).resolve()
        cwd = os.getcwd()
        with tempfile.TemporaryDirectory() as tmp:
            os.chdir(tmp)
            try:
                printed = run_page(page, check=False)
            finally:
                os.chdir(cwd)
        text = page.read_text()
        for b, out in sorted(printed, key=lambda bo: -(bo[0].output_span or (0, 0))[0]):
            if b.output_span is not None:
                text = text[: b.output_span[0]] + out + text[b.output_span[1]:]
        page.write_text(text)
        print(f"{page.relative_to(ROOT)}: {sum(b.output_span is not None for b, _ in printed)} outputs written")


if __name__ == "__main__":
    import sys

    write_outputs(sys.argv[1:] or PAGES)


def test_the_cli_reference_shows_every_command():
    import argparse
    import importlib.util

    from mcquad.cli import build_parser

    spec = importlib.util.spec_from_file_location("cli_reference", DOCS / "hooks" / "cli_reference.py")
    hook = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(hook)
    assert hook.MARKER in (DOCS / "cli.md").read_text()
    page = hook.on_page_markdown((DOCS / "cli.md").read_text(), None, None, None)
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    for name in sub.choices:
        assert f"## mcquad {name}\n" in page and f"usage: mcquad {name}" in page, name
    assert hook.MARKER not in page


def test_the_api_reference_covers_the_public_api():
    api = (DOCS / "api.md").read_text()
    for obj in ("mcquad.evaluate.evaluate", "mcquad.quadrature", "mcquad.estimator"):
        assert f"::: {obj}\n" in api, obj
