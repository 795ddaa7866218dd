"""Print pip constraints that pin every requirement in pyproject.toml to its lower bound.

.ci/run installs its second environment with these, so each range's floor is tested as well as its newest
release. The pins are read from pyproject.toml each time and cannot drift from it. A requirement without
a `>=` floor is an error: a range must say what it was tested from. The build requirements are pinned too
(pip's build environment reads PIP_CONSTRAINT), so the oldest setuptools allowed builds the project.
"""

from __future__ import annotations

import re
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
REQUIREMENT = re.compile(r"^\s*([A-Za-z0-9][A-Za-z0-9._-]*)\s*(\[[^\]]*\])?\s*(.*?)\s*(;.*)?$")


def _normal(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def lower_bounds(pyproject: dict) -> list[str]:
    project = pyproject["project"]
    own = _normal(project["name"])
    requirements = [*pyproject["build-system"]["requires"], *project.get("dependencies", [])]
    for extra in project.get("optional-dependencies", {}).values():
        requirements += extra
    pins: dict[str, str] = {}
    for req in requirements:
        match = REQUIREMENT.match(req)
        if match is None:
            raise SystemExit(f"lower_bounds: cannot read the requirement {req!r}")
        name, _, spec, marker = match.groups()
        if _normal(name) == own:  # the project's own extras, pinned where they are declared
            continue
        if marker:
            raise SystemExit(f"lower_bounds: {req!r} has an environment marker; pin it by hand")
        floors = re.findall(r">=\s*([0-9][^,\s]*)", spec)
        if len(floors) != 1:
            raise SystemExit(f"lower_bounds: {req!r} needs exactly one '>=' lower bound")
        pin = f"{_normal(name)}=={floors[0]}"
        if pins.setdefault(_normal(name), pin) != pin:
            raise SystemExit(f"lower_bounds: {name} has two different lower bounds")
    return sorted(pins.values())


if __name__ == "__main__":
    path = Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "pyproject.toml"
    print("\n".join(lower_bounds(tomllib.loads(path.read_text()))))
