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
