"""The documentation runs: every ```python block of README.md and docs/*.md, and every `mvsblocks` command line.

Each Markdown file runs in its own subprocess (so registries and global settings a snippet changes do
not leak into other tests), in an empty temporary working directory, with one torch thread; each block
in it runs in a fresh namespace, so every snippet must define its own inputs. A block whose first line
is ``# not run: <reason>`` is skipped, visibly, with that reason. Bash blocks are not run, but each
``mvsblocks ...`` command in them must parse with the real command-line parser.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import re
import shlex
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from mvsblocks.apps.cli.main import _build_parser

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
FENCE = re.compile(r"^```\s*([\w+-]*)\s*$")
NOT_RUN = re.compile(r"#\s*not run:\s*(\S.*)$")
SETUP_DEMO = 'pip install torch==2.13.0 && pip install -e ".[cli]" && mvsblocks demo'
SETUP_TESTS = 'pip install torch==2.13.0 && pip install -e ".[dev]" && python -m pytest -q'
SLOW = "python -m pytest -q -m slow"

RUNNER = textwrap.dedent(
    """
    import json, sys, traceback
    import torch
    torch.set_num_threads(1)
    results = []
    for block in json.load(sys.stdin):
        namespace = {"__name__": "__doc_snippet__"}
        try:
            exec(compile(block["code"], block["where"], "exec"), namespace)
            results.append({"where": block["where"], "error": None})
        except BaseException:
            results.append({"where": block["where"], "error": traceback.format_exc(limit=-3)})
    print("@@RESULTS@@" + json.dumps(results))
    """
)


def fenced_blocks(path: Path) -> list[tuple[str, int, str]]:
    """``(language, first code line number, code)`` of every fenced block in a Markdown file."""
    blocks, language, start, lines = [], None, 0, []
    for number, line in enumerate(path.read_text().splitlines(), 1):
        match = FENCE.match(line.strip())
        if language is None and match:
            language, start, lines = match.group(1).lower(), number + 1, []
        elif language is not None and line.strip() == "```":
            blocks.append((language, start, "\n".join(lines) + "\n"))
            language = None
        elif language is not None:
            lines.append(line)
    assert language is None, f"{path.name}: unclosed code fence opened at line {start - 1}"
    return blocks


def _where(path: Path, line: int) -> str:
    return f"{path.relative_to(ROOT) if path.is_relative_to(ROOT) else path.name}:{line}"


def python_blocks(path: Path) -> list[dict]:
    out = []
    for language, line, code in fenced_blocks(path):
        if language not in ("python", "py"):
            continue
        first = code.lstrip().splitlines()[0] if code.strip() else ""
        reason = NOT_RUN.match(first)
        out.append({"where": _where(path, line), "code": code, "not_run": reason and reason.group(1)})
    return out


def mvsblocks_commands(path: Path) -> list[tuple[str, list[str]]]:
    """``(where, argv)`` of each ``mvsblocks`` command (also after ``&&`` or ``-m``) in the bash blocks."""
    commands = []
    for language, start, code in fenced_blocks(path):
        if language not in ("bash", "sh", "shell", "console"):
            continue
        joined = code.replace("\\\n", " ")
        for offset, line in enumerate(joined.splitlines()):
            line = line.split(" #")[0].strip()
            if line.startswith("#"):
                continue
            for part in line.split("&&"):
                words = shlex.split(part)
                if "-m" in words and words[words.index("-m") + 1 :][:1] == ["mvsblocks"]:
                    words = words[words.index("-m") + 1 :]
                if words[:1] == ["mvsblocks"]:
                    argv = [w for w in words[1:] if w != "..."]  # `...`: "and the usual options"
                    commands.append((_where(path, start + offset), argv))
    return commands


def run_snippets(blocks: list[dict], cwd: Path) -> list[str]:
    """Run each block in a fresh namespace, all in one subprocess in ``cwd``; the failures, with tracebacks."""
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MPLBACKEND": "Agg", "PYTHONPATH": str(ROOT)}
    proc = subprocess.run(
        [sys.executable, "-c", RUNNER],
        input=json.dumps(blocks),
        capture_output=True,
        text=True,
        cwd=cwd,
        env=env,
        timeout=600,
    )
    marker = [line for line in proc.stdout.splitlines() if line.startswith("@@RESULTS@@")]
    assert marker, f"snippet runner crashed (rc {proc.returncode}):\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    results = json.loads(marker[-1][len("@@RESULTS@@") :])
    assert [r["where"] for r in results] == [b["where"] for b in blocks]
    return [f"--- {r['where']}\n{r['error']}" for r in results if r["error"]]


def parse_errors(commands: list[tuple[str, list[str]]]) -> list[str]:
    """The ``mvsblocks`` command lines that the real parser rejects, with its message."""
    parser, errors = _build_parser(), []
    for where, argv in commands:
        stderr = io.StringIO()
        try:
            with contextlib.redirect_stderr(stderr):
                parser.parse_args(argv)
        except SystemExit:  # argparse reports and exits
            errors.append(f"{where}: `mvsblocks {' '.join(argv)}`: {stderr.getvalue().strip()}")
    return errors


@pytest.mark.parametrize("path", DOCS, ids=lambda p: str(p.relative_to(ROOT)))
def test_python_snippets_run(path, tmp_path):
    blocks = python_blocks(path)
    for block in blocks:
        if block["not_run"]:
            print(f"{block['where']}: not run ({block['not_run']})")
    runnable = [b for b in blocks if not b["not_run"]]
    if runnable:
        failures = run_snippets(runnable, tmp_path)
        assert not failures, "documentation snippets failed:\n" + "\n".join(failures)


@pytest.mark.parametrize("path", DOCS, ids=lambda p: str(p.relative_to(ROOT)))
def test_mvsblocks_commands_parse(path):
    errors = parse_errors(mvsblocks_commands(path))
    assert not errors, "\n".join(errors)


def test_the_harness_catches_a_broken_snippet_and_a_bad_command(tmp_path):
    doc = tmp_path / "broken.md"
    doc.write_text(
        "```python\nx = 1\n```\n\n```python\nprint(x)  # not defined here: every block is fresh\n```\n\n"
        "```python\n# not run: needs a GPU\nraise SystemExit(1)\n```\n\n"
        "```bash\nmvsblocks demo --seed 1  # fine\npip install x && mvsblocks train --no-such-flag\n```\n"
    )
    blocks = python_blocks(doc)
    assert [b["not_run"] for b in blocks] == [None, None, "needs a GPU"]
    failures = run_snippets(blocks[:2], tmp_path)
    assert len(failures) == 1 and "broken.md:6" in failures[0] and "NameError" in failures[0]
    errors = parse_errors(mvsblocks_commands(doc))
    assert len(errors) == 1 and "broken.md:16" in errors[0] and "--no-such-flag" in errors[0]


def test_extraction_finds_the_snippets_and_commands():
    readme = python_blocks(ROOT / "README.md")
    assert readme and all(not b["not_run"] for b in readme)
    commands = {tuple(argv) for _, argv in mvsblocks_commands(ROOT / "README.md")}
    assert ("demo",) in commands  # after `pip install ... &&`
    assert ("train", "--out", "runs/ddp") in commands  # after `torchrun ... -m`, with `...` dropped
    for name in ("blocks.md", "weights.md"):
        assert python_blocks(ROOT / "docs" / name), name


def test_readme_keeps_the_setup_commands():
    text = (ROOT / "README.md").read_text()
    bash = [code for language, _, code in fenced_blocks(ROOT / "README.md") if language == "bash"]
    assert any(SETUP_DEMO in code for code in bash), SETUP_DEMO
    assert any(SETUP_TESTS in code for code in bash), SETUP_TESTS
    assert SLOW in text


def test_readme_points_to_the_casmvsnet_adapter():
    for path in (ROOT / "README.md", ROOT / "docs" / "blocks.md"):
        text = path.read_text()
        for name in ("casmvsnet_projection_matrices", "cameras_from_casmvsnet", "cameras_to_casmvsnet"):
            assert name in text, (path.name, name)
