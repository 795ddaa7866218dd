"""Write the hard-case corpus of tests/test_hard_cases.py as scenario files, for `mmsim compare`.

    python benchmarks/hard_cases.py hard/     # then: mmsim compare hard/*.toml --controllers guarded,whole_body_mink

Each case becomes FOLDER/<case>.toml (the folder is created; files there of the same names are replaced).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))

from test_hard_cases import CORPUS  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folder", type=Path, help="where to write the scenario files")
    args = ap.parse_args(argv)
    args.folder.mkdir(parents=True, exist_ok=True)
    for case, text in CORPUS.items():
        (args.folder / f"{case}.toml").write_text(text)
    print(f"{len(CORPUS)} scenarios in {args.folder}: {', '.join(CORPUS)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
