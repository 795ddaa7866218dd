"""README.md's set-up commands are the ones CI runs, and its Python example runs."""

import os
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _commands(text: str) -> list[str]:
    lines = text.splitlines()
    return [ln for i, ln in enumerate(lines) if ln.startswith("python3 -m venv") and lines[i - 1].startswith("```")]


def test_ci_runs_the_readme_test_command():
    readme = _commands((ROOT / "README.md").read_text())
    test_command = [c for c in readme if "pytest" in c]
    assert len(test_command) == 1
    assert test_command[0] in (ROOT / ".ci" / "run").read_text().splitlines()


def test_readme_main_job_runs_a_shipped_scenario_to_an_rrd():
    readme = _commands((ROOT / "README.md").read_text())
    main_job = [c for c in readme if "mmsim run" in c]
    assert len(main_job) == 1 and readme.index(main_job[0]) == 0  # the README opens with it
    words = main_job[0].split()
    scenario = words[words.index("run") + 1]
    assert (ROOT / scenario).is_file() and words[words.index("--rrd") + 1].endswith(".rrd")


def _python_examples() -> list[str]:
    return re.findall(r"^```python\n(.*?)^```", (ROOT / "README.md").read_text(), flags=re.S | re.M)


def test_readme_python_example_runs_from_any_folder(tmp_path):
    example = _python_examples()[0]
    probe = example + "\nassert result.summary()['scenario'] == 'u_turn' and result.P_step.size > 0\n"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}  # this checkout's mmsim, run from an unrelated folder
    proc = subprocess.run([sys.executable, "-c", probe], cwd=tmp_path, env=env, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr


def test_readme_assert_holds_example_runs_and_can_fail(tmp_path):
    """The first test of README's CI example passes as written; the same call fails, with the verdict's
    reason, for a run that cannot finish (2 s of the U-turn)."""
    example = _python_examples()[1]
    probe = example + (
        "\ntest_the_u_turn_holds()\n"
        "try:\n    assert_holds('u_turn', duration=2.0)\nexcept AssertionError as e:\n    print(e)\n"
        "else:\n    raise SystemExit('a 2 s U-turn held')\n")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run([sys.executable, "-c", probe], cwd=tmp_path, env=env, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert "incomplete: the path was not finished" in proc.stdout


def test_bare_commands_come_after_the_advice_to_activate_the_venv():
    """A fresh shell finds neither `mmsim` nor the venv's `python`: README says to activate it before the first
    example that calls them bare."""
    text = (ROOT / "README.md").read_text()
    advice = text.index(". .venv/bin/activate")
    blocks = re.finditer(r"^```(?:sh|text)?\n(.*?)^```", text, flags=re.S | re.M)
    bare = [m.start() for m in blocks
            if re.search(r"^(\$ )?(mmsim|python) ", m.group(1), flags=re.M)]
    assert bare and min(bare) > advice
