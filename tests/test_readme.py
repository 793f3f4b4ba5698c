"""Every command the README shows works when typed in order on a fresh clone, and so does
every block of the guide marked runnable.

The README's fenced `bash` blocks are run line by line, in order, in a copy of the tracked
files (a fresh clone minus .git), with the test's virtual environment as `.venv`; `python`
blocks are run with that environment's interpreter. The set-up block (the first one) is
what `.ci/run` runs before the tests, so here its install steps are only checked to be
what CI runs, and its main job (`.venv/bin/ilc-pin run ...`) is run in the copy. A command
that serves until Ctrl-C (`ilc-pin view`) must print its URL, then is stopped.

Then, in the same copy (after the tour, as a reader who followed it has it), every block of
the guide whose fence's info string is exactly `bash runnable` (or `python runnable`) is run
the same way, page by page in the order of mkdocs.yml's navigation.
"""

from __future__ import annotations

import os
import re
import shlex
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from conftest import ROOT
from docs_pages import blocks, docs_dir, nav_pages, runnable_blocks

SERVES = ("ilc-pin view",)


HEREDOC = re.compile(r"<<-?\s*'?\"?(\w+)'?\"?")


def commands(body: str) -> list[str]:
    """Shell commands of a bash block: comments dropped, continuation lines joined, a
    here-document (`cat > f <<'EOF'` ... `EOF`) kept whole, as written, with its command."""
    out, pending, here = [], "", None
    for raw in body.splitlines():
        if here is not None:  # inside a here-document: the text as it is
            out[-1] += "\n" + raw
            if raw.strip() == here:
                here = None
            continue
        line = raw.split(" #")[0].rstrip() if not raw.lstrip().startswith("#") else ""
        opened = HEREDOC.search(line)
        if opened and not pending:
            out.append(line.strip())
            here = opened.group(1)
            continue
        if not line.strip() and not pending:
            continue
        if line.endswith("\\"):
            pending += line[:-1].strip() + " "
            continue
        out.append((pending + line.strip()).strip())
        pending = ""
    return [c for c in out if c]


def fresh_copy(dest: Path) -> Path:
    names = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True,
                           check=True).stdout.decode().split("\0")
    for name in filter(None, names):
        src = ROOT / name
        if src.is_file():
            (dest / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / name)
    (dest / ".venv").symlink_to(Path(sys.prefix))
    return dest


def _env(clone: Path) -> dict[str, str]:
    # the clone's own package, as an editable install in the clone would give
    return dict(os.environ, PYTHONPATH=str(clone), MPLBACKEND="Agg")


def run_shell(command: str, clone: Path, timeout: float = 600, where: str = "README") -> None:
    env = _env(clone)
    line = f"source .venv/bin/activate && {command}"
    if command.startswith(SERVES):
        proc = subprocess.Popen(["bash", "-c", line], cwd=clone, env=env, text=True,
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                start_new_session=True)
        try:
            deadline, seen = time.monotonic() + 120, ""
            while time.monotonic() < deadline and "open http" not in seen:
                chunk = proc.stdout.readline()
                if not chunk and proc.poll() is not None:
                    break
                seen += chunk
            assert "open http://127.0.0.1" in seen, f"{command!r} printed:\n{seen}"
        finally:  # the server and anything it started, by the process group of its pid
            os.killpg(proc.pid, signal.SIGINT)
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(timeout=30)
        return
    done = subprocess.run(["bash", "-c", line], cwd=clone, env=env, capture_output=True,
                          text=True, timeout=timeout)
    assert done.returncode == 0, (f"{where} command failed (exit {done.returncode}): "
                                  f"{command}\n{done.stdout[-3000:]}\n{done.stderr[-3000:]}")


def run_python(body: str, clone: Path, where: str = "README") -> None:
    done = subprocess.run([sys.executable, "-c", body], cwd=clone, env=_env(clone),
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, f"{where} Python block failed:\n{body}\n{done.stderr}"


def readme_blocks() -> list[tuple[str, str]]:
    """(language, body) of the README's fenced blocks, in order."""
    return [(info.split()[0] if info else "", body)
            for info, body in blocks((ROOT / "README.md").read_text())]


def setup_block() -> str:
    return next(b for lang, b in readme_blocks() if lang == "bash")


def test_the_readme_set_up_is_what_ci_runs() -> None:
    ci = (ROOT / ".ci" / "run").read_text()
    for command in commands(setup_block()):
        for part in command.split("&&"):
            part = part.strip()
            exe = shlex.split(part)[0].removeprefix(".venv/bin/")
            assert exe in ci, f"set-up step {part!r} is not what .ci/run runs"


@pytest.fixture(scope="module")
def toured(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A fresh copy in which every command of the README has run, in order."""
    clone = fresh_copy(tmp_path_factory.mktemp("readme") / "clone")
    for command in commands(setup_block()):  # the set-up's main job, as a newcomer has it
        for part in command.split("&&"):
            if part.strip().startswith(".venv/bin/ilc-pin"):
                run_shell(part.strip(), clone)
    first = True
    for lang, body in readme_blocks():
        if lang == "bash":
            if first:
                first = False
                continue
            for command in commands(body):
                run_shell(command, clone)
        elif lang == "python":
            run_python(body, clone)
    return clone


@pytest.mark.slow
def test_every_readme_command_works_in_order_on_a_fresh_clone(toured: Path) -> None:
    import json

    summary = json.loads((toured / "runs" / "ex1b_law2b" / "summary.json").read_text())
    assert summary["stop_reason"] == "converged" and summary["iterations"] == 27
    assert (toured / "runs" / "paper" / "table.md").is_file()


@pytest.mark.slow
def test_every_runnable_block_of_the_guide_works_in_order_after_the_tour(toured: Path
                                                                         ) -> None:
    base = docs_dir(toured)
    ran = 0
    for page in nav_pages(toured):
        for lang, body in runnable_blocks((base / page).read_text()):
            where = f"{base.name}/{page}"
            if lang == "bash":
                for command in commands(body):
                    run_shell(command, toured, where=where)
            else:
                run_python(body, toured, where=where)
            ran += 1
    assert ran > 0, "no block of the guide is marked runnable"


def test_runnable_blocks_are_the_ones_marked_exactly_so() -> None:
    text = ("```bash runnable\nilc-pin robots\n```\n"
            "```bash\nilc-pin step c.yaml --session s\n```\n"
            "````markdown\n```bash runnable\nshown, not run\n```\n````\n"
            "```python runnable\nprint(1)\n```\n"
            "```bash runnable-ish\nno\n```\n")
    assert runnable_blocks(text) == [("bash", "ilc-pin robots\n"), ("python", "print(1)\n")]


def test_the_command_parser_joins_continuations_and_drops_comments() -> None:
    body = "ilc-pin run a.yaml   # learn\n# a comment\nilc-pin step c.yaml \\\n  --session s\n"
    assert commands(body) == ["ilc-pin run a.yaml", "ilc-pin step c.yaml --session s"]
