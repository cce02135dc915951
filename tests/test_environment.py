"""The environment is the lock: setup installs every package, transitive ones included, at the version of
requirements/constraints.txt, so that two clones months apart run the same numpy (and collect the same data)."""

import re
from importlib import metadata
from pathlib import Path

LOCK = Path(__file__).resolve().parents[1] / "requirements" / "constraints.txt"


def canonical(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def locked() -> dict[str, str]:
    pins = {}
    for line in LOCK.read_text().splitlines():
        line = line.split("#")[0].strip()
        if line:
            name, version = line.split("==")
            pins[canonical(name)] = version
    return pins


def test_every_installed_package_is_at_its_locked_version_and_none_is_unlocked():
    pins = locked()
    installed = {canonical(d.metadata["Name"]): d.version for d in metadata.distributions()}
    installed.pop("wldm")
    wrong = {n: (v, pins[n]) for n, v in installed.items() if n in pins and v.split("+")[0] != pins[n]}
    assert not wrong, f"installed (version, locked): {wrong}; run scripts/setup.sh, or scripts/lock.sh to relock"
    unlocked = sorted(set(installed) - set(pins))
    assert not unlocked, f"installed but not in {LOCK.name}: {unlocked}; relock with scripts/lock.sh"
    missing = sorted(set(pins) - set(installed))
    assert not missing, f"locked but not installed: {missing}"
    assert pins["torch"] == "2.13.0" and pins["mujoco"] == "3.3.0"  # the project's own pins hold in the lock
