"""Regenerate README's controller table: run the `mmsim compare` command README names, write its Markdown
between README's markers.

    python benchmarks/compare_controllers.py            # README.md, in place (about 2.5 min on 2 CPUs)
    python benchmarks/compare_controllers.py --print    # the table only, README untouched

The command is the begin marker's (`<!-- mmsim compare ... -->`), run in the checkout (so its scenarios/
are the ones compared) with this checkout's mmsim, whether or not it is installed. README is rewritten only
when the command ran to the end (exit status 0 or 1: every run has a verdict).
"""

from __future__ import annotations

import argparse
import os
import re
import shlex
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
BEGIN = re.compile(r"^<!-- (mmsim compare [^\n]*?) -->\n", re.M)
END = "<!-- end of mmsim compare -->\n"


def section(text: str) -> tuple[str, int, int]:
    """(the command, where the table starts, where it ends) in README's text; ValueError without markers."""
    begin = BEGIN.search(text)
    end = text.find(END, begin.end() if begin else 0)
    if begin is None or end < 0:
        raise ValueError(f"README.md has no `<!-- mmsim compare ... -->` ... `{END.strip()}` section")
    return begin.group(1), begin.end(), end


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--print", action="store_true", help="print the table; do not rewrite README.md")
    args = ap.parse_args(argv)
    text = README.read_text()
    command, start, end = section(text)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "table.md"
        argv_ = [sys.executable, "-m", "mmsim", *shlex.split(command)[1:], "--out", str(out)]
        env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, (str(ROOT), os.environ.get("PYTHONPATH"))))}
        print(f"running: {command} --out {out.name}", file=sys.stderr, flush=True)
        code = subprocess.run(argv_, cwd=ROOT, env=env, stdout=subprocess.DEVNULL).returncode
        if code not in (0, 1):
            print(f"mmsim compare exited with {code}; README.md left as it was", file=sys.stderr)
            return code
        table = out.read_text()
    if args.print:
        print(table, end="")
    else:
        README.write_text(text[:start] + table + text[end:])
        print(f"README.md: the table of `{command}` written", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
