"""What the README says about installing, the tutorials and MathJax is true (issue 21, item 13)."""

import ast
import pathlib
import re

ROOT = pathlib.Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text()
WORDS = {"one": 1, "two": 2, "three": 3, "four": 4, "five": 5, "six": 6, "seven": 7, "eight": 8}


def test_two_commands_for_a_fresh_machine_are_two():
    m = re.search(r"(\w+) commands for a fresh machine:\s*```bash\n(.*?)```", README, re.S)
    assert m, "the install section is gone"
    commands = [line for line in m[2].splitlines() if line.strip() and not line.lstrip().startswith("#")]
    assert WORDS[m[1].lower()] == len(commands) == 2
    assert "lqempc reproduce" in commands[0] and "pip install ." in commands[0]
    assert "pytest" in commands[1] and '".[test]"' in commands[1]


def test_the_tutorial_count_is_the_notebooks():
    notebooks = sorted((ROOT / "docs" / "tutorials").glob("*.ipynb"))
    m = re.search(r"(\w+) tutorials and their\s+solutions, (\w+) notebooks executed", README)
    assert m, "the README no longer counts the tutorials"
    assert WORDS[m[2]] == len(notebooks) and WORDS[m[1]] == len(notebooks) - 1  # solutions.ipynb
    listed = set(re.findall(r"`docs/tutorials/(\w+)\.ipynb`", README))
    assert listed == {p.stem for p in notebooks} - {"solutions"}
    index = (ROOT / "docs" / "index.rst").read_text()
    assert all(f"tutorials/{p.stem}" in index for p in notebooks)


def test_the_mathjax_note_names_the_version_the_pages_load():
    conf = (ROOT / "docs" / "conf.py").read_text()
    path = next(ast.literal_eval(node.value) for node in ast.parse(conf).body
                if isinstance(node, ast.Assign) and getattr(node.targets[0], "id", "") == "mathjax_path")
    version = re.search(r"mathjax@(\d+)/", path)[1]
    assert f"MathJax {version}" in README and "es5" not in README  # MathJax 4 has no es5/ folder
    assert f"npm install mathjax@{version}" in README and "LQEMPC_MATHJAX" in conf
