"""The README's code sections as a user would copy them: files at the paths their first lines name, and the
section's shell commands."""

import re
from pathlib import Path


def readme_section(readme: Path, title: str) -> list[tuple[str, str]]:
    """``(language, code)`` of every fenced block in the README section ``## title``."""
    section = readme.read_text().split(f"\n## {title}\n", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"```(\w+)\n(.*?)```", section, re.S)


def write_section(readme: Path, title: str, folder: Path) -> tuple[list[str], list[str]]:
    """Write the section's files under ``folder`` (each at the path its first comment names); ``(commands, exports)`` of its bash blocks, comments dropped."""
    commands, exports = [], []
    for language, code in readme_section(readme, title):
        if language == "bash":
            lines = [line.split("#")[0].strip() for line in code.splitlines() if line.strip() and not line.startswith("#")]
            exports += [line.removeprefix("export ") for line in lines if line.startswith("export ")]
            commands += [line for line in lines if not line.startswith("export ")]
            continue
        named = next(line for line in code.splitlines() if not line.startswith("# @"))  # (Hydra's header first)
        path = folder / named.lstrip("# ").split(" ")[0]
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(code)
    return commands, exports


def enter_user_folder(monkeypatch, folder: Path, exports: list[str]) -> None:
    """Work from ``folder`` as a user who ran the section's ``export PYTHONPATH=.`` there: this process and the
    ones it starts import the user's package from it; wldm's config folders are the user's to name."""
    assert exports == ["PYTHONPATH=."]  # what a new interpreter (or a worker process) then puts first on sys.path
    import sys

    (folder / "my_pkg" / "__init__.py").touch()
    monkeypatch.chdir(folder)
    monkeypatch.setenv("WLDM_CONFIG_PATH", "")  # (restored after the test: the CLI sets it)
    monkeypatch.setenv("PYTHONPATH", str(folder))
    monkeypatch.setattr(sys, "path", [str(folder), *(p for p in sys.path if p not in ("", ".", str(folder)))])
