"""Every Python code block of the READMEs runs as written, each in a fresh process from the
repository root (as a reader would paste it)."""

import re
import subprocess
import sys

import pytest

from conftest import REPO

READMES = [REPO / "README.md", REPO / "crates" / "python" / "README.md"]


def blocks():
    out = []
    for readme in READMES:
        text = readme.read_text()
        for i, code in enumerate(re.findall(r"```python\n(.*?)```", text, flags=re.S)):
            out.append(pytest.param(code, id=f"{readme.relative_to(REPO)}#{i}"))
    return out


def test_the_readmes_have_python_blocks():
    assert len(blocks()) >= 5


@pytest.mark.parametrize("code", blocks())
def test_a_readme_block_runs_on_its_own(code):
    r = subprocess.run(
        [sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=600
    )
    assert r.returncode == 0, f"stdout:\n{r.stdout}\nstderr:\n{r.stderr}"


def test_the_readme_blocks_type_check(tmp_path):
    """mypy accepts every block against the package's stubs (CI installs mypy)."""
    pytest.importorskip("mypy")
    files = []
    for i, param in enumerate(blocks()):
        f = tmp_path / f"block{i}.py"
        f.write_text(param.values[0])
        files.append(str(f))
    r = subprocess.run(
        [sys.executable, "-m", "mypy", "--ignore-missing-imports", "--no-incremental", *files],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, r.stdout + r.stderr
