"""The tables of `mmsim compare` (rows of `mmsim.compare.run_cell`): Markdown, CSV or JSON, chosen by the
extension of `--out`.

Markdown is two tables, scenarios down and controllers across (README's controller table is this output):
the workspace and completion of each run, then its path error; and a third for the scenarios with a tool
task, if any: the angle of R_desired^T R_actual of the simulated tool frame (`max 0.06 / RMS 0.03 deg`). A cell of the first reads

    ok: margin 99 mm, done at 42.3 s        the workspace held at every physics step; the path's end reached
    **violated**: 6548 steps, 37 mm out     physics steps outside [P_min, P_max], and the worst excursion
    **incomplete**: margin 12 mm, 57 %      any other status: the smallest margin and the share of the path
    **interrupted**: not run                Ctrl-C or SIGTERM came before the run finished

and of the second `max 18.2 / RMS 6.1 mm`: the 3-D distance of the actual wrist to the desired path. CSV
is one line per run with every number in SI units (with `--ik both`, mink's largest difference from the
analytic joint rates; with a tool task, its orientation errors in degrees and its tool point's path error); JSON is the whole payload (rows with their series).
"""

from __future__ import annotations

import csv
import io
import json
import os

FORMATS = {".md": "markdown", ".csv": "csv", ".json": "json"}
CSV_COLUMNS = ("scenario", "controller", "spec", "ik", "status", "reason", "at_s", "violations", "min_margin_m",
               "worst_excursion_m", "max_path_error_m", "rms_path_error_m", "completed", "completed_at_s",
               "progress_fraction", "sim_time_s", "wall_time_s", "ik_max_difference_rad_s",
               "max_orientation_error_deg", "rms_orientation_error_deg", "max_tool_path_error_m")
WORKSPACE_TITLE = "Workspace and completion"
PATH_ERROR_TITLE = "Path error (max / RMS)"
ORIENTATION_TITLE = "Tool orientation error (max / RMS), the scenarios with a tool task"


def table_format(path: str, flag: str = "--out") -> str:
    """The format the extension of path stands for; UsageError for any other."""
    from mmsim.errors import UsageError

    ext = os.path.splitext(path)[1].lower()
    if ext not in FORMATS:
        raise UsageError(f"{flag} {path}: unknown table format {ext or '(no extension)'!r}; "
                         f"one of {', '.join(FORMATS)} (Markdown, CSV, JSON)")
    return FORMATS[ext]


def _mm(x: float | None) -> str:
    return "n/a" if x is None else f"{1000 * x:.0f} mm"


def workspace_cell(row: dict) -> str:
    """The first table's cell: the verdict, then the violating steps and the worst excursion, or the margin."""
    status = row["verdict"]["status"]
    if status == "ok":
        return f"ok: margin {_mm(row['min_margin_m'])}, done at {row['completed_at_s']:.1f} s"
    if status == "violated":
        return f"**violated**: {row['violations']} steps, {_mm(row['worst_excursion_m'])} out"
    if status == "interrupted":
        return "**interrupted**: not run"
    return f"**{status}**: margin {_mm(row['min_margin_m'])}, {100 * row['progress_fraction']:.0f} %"


def path_error_cell(row: dict) -> str:
    hi, rms = row["max_path_error_m"], row["rms_path_error_m"]
    if hi is None or rms is None:
        return "n/a"
    return f"max {1000 * hi:.1f} / RMS {1000 * rms:.1f} mm"


def orientation_cell(row: dict) -> str:
    hi, rms = row.get("max_orientation_error_deg"), row.get("rms_orientation_error_deg")
    if hi is None or rms is None:
        return "n/a"
    return f"max {hi:.2f} / RMS {rms:.2f} deg"


def _grid(rows: list[dict], cell) -> list[str]:
    scenarios = list(dict.fromkeys(r["scenario"] for r in rows))
    controllers = list(dict.fromkeys(r["controller"] for r in rows))
    at = {(r["scenario"], r["controller"]): r for r in rows}
    lines = ["| scenario | " + " | ".join(map(_escaped, controllers)) + " |", "|---|" + "---|" * len(controllers)]
    for sc in scenarios:
        cells = (_escaped(cell(at[sc, c])) if (sc, c) in at else "" for c in controllers)
        lines.append(f"| {_escaped(sc)} | " + " | ".join(cells) + " |")
    return lines


def _escaped(text: str) -> str:
    """A table cell's text: a `|` in it (a scenario's name, a reason) written `\\|`, so it ends no cell."""
    return text.replace("|", "\\|")


def markdown(rows: list[dict]) -> str:
    """The tables of the module docstring, each under its title in bold."""
    lines = [f"**{WORKSPACE_TITLE}**", "", *_grid(rows, workspace_cell), "",
             f"**{PATH_ERROR_TITLE}**", "", *_grid(rows, path_error_cell)]
    tool = [r for r in rows if r.get("tool_task")]
    if tool:
        lines += ["", f"**{ORIENTATION_TITLE}**", "", *_grid(tool, orientation_cell)]
    return "\n".join(lines) + "\n"


def csv_text(rows: list[dict]) -> str:
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(CSV_COLUMNS)
    for r in rows:
        v = r["verdict"]
        flat = {**r, "status": v["status"], "reason": v["reason"], "at_s": v["at_s"]}
        writer.writerow(["" if flat.get(k) is None else flat[k] for k in CSV_COLUMNS])
    return out.getvalue()


def render(payload: dict, fmt: str) -> str:
    """The text of `--out` in a format of FORMATS' values; payload as `mmsim compare` builds it."""
    if fmt == "markdown":
        return markdown(payload["runs"])
    if fmt == "csv":
        return csv_text(payload["runs"])
    return json.dumps(payload, indent=1, allow_nan=False) + "\n"
