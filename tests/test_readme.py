"""The README's two set-up commands are what CI runs."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _setup_commands() -> list[str]:
    text = (ROOT / "README.md").read_text()
    section = text.split("## Set up", 1)[1].split("\n## ", 1)[0]
    return [block.strip() for block in re.findall(r"```\n(.*?)```", section, flags=re.S)]


def test_exactly_two_setup_commands_and_ci_runs_the_test_one():
    commands = _setup_commands()
    setup = [c for c in commands if "venv" in c]
    assert len(setup) == 2, setup
    main_job, tests = setup
    assert main_job.endswith("pushtrack demo") and "pip install ." in main_job
    assert "pytest" in tests
    assert tests in (ROOT / ".ci" / "run").read_text()
