import pathlib
import re


def test_readme_example_runs(capsys):
    text = (pathlib.Path(__file__).parent.parent / "README.md").read_text()
    block = re.search(r"## Quick example\s+```python\n(.*?)```", text, re.S).group(1)
    assert len(block.strip().splitlines()) <= 20
    exec(compile(block, "README.md", "exec"), {})
    out = capsys.readouterr().out
    assert "[-100. -200.]" in out and "True" in out


def test_cli_version_and_help():
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-m", "lqempc.cli", "--version"], capture_output=True, text=True)
    assert r.returncode == 0 and r.stdout.startswith("lqempc ")
    r = subprocess.run([sys.executable, "-m", "lqempc.cli", "--help"], capture_output=True, text=True)
    assert r.returncode == 0 and "usage: lqempc" in r.stdout


def test_readme_continuous_time_example_runs(capsys):
    text = (pathlib.Path(__file__).parent.parent / "README.md").read_text()
    block = re.search(r"## Continuous-time models.*?```python\n(.*?)```", text, re.S).group(1)
    assert len(block.strip().splitlines()) <= 12
    exec(compile(block, "README.md", "exec"), {})
    out = capsys.readouterr().out
    assert "local_strict_dissipativity" in out and "lq_ocp_convex" in out
