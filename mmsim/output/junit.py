"""JUnit XML reports, the form CI systems show test results in: `mmsim check --junit REPORT.xml` (a test case
a scenario) and `mmsim sweep --junit REPORT.xml` (a test case a trial).

The layout is the Jenkins/xunit `junit-10` schema's, which pytest's `--junitxml` also writes and GitLab
(`artifacts:reports:junit`) and GitHub's test-report actions read: `<testsuites>` holding `<testsuite>`s,
each with its `<properties>` and its `<testcase>`s. A case that did not hold has one `<failure>` whose `type`
is how it failed (the verdict's status, or `path_error`) and whose message is the reason; a case that was not
run (the check was interrupted first) is `<skipped>`. The schema allows properties on a suite only, so
`mmsim check` writes each scenario as a suite of one case, its summary's numbers as the suite's properties
(flattened to dotted names: `workspace.violations`, `tracking.max_path_error_m`), and `mmsim sweep` one
suite, the sweep's totals as its properties and each trial's drawn values and outcome as its case's output.
"""

from __future__ import annotations

import json
import os
import re
import time
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Mapping, Sequence
from typing import NamedTuple

from mmsim.output.files import write_atomic

# Characters XML 1.0 cannot hold (control characters, lone surrogates): written as \xNN instead.
_NOT_XML = re.compile("[^\u0009\u000a\u000d\u0020-\ud7ff\ue000-\ufffd\U00010000-\U0010ffff]")


class Case(NamedTuple):
    """One `<testcase>`."""

    name: str
    classname: str  # the group a CI lists the case under
    time_s: float  # wall time [s]
    failure: str | None = None  # the `<failure>`'s type: how it failed; None when it held
    message: str | None = None  # the failure's reason, or why the case was skipped
    skipped: bool = False
    output: str | None = None  # the case's `<system-out>`


class Suite(NamedTuple):
    """One `<testsuite>`."""

    name: str
    cases: Sequence[Case]
    properties: Sequence[tuple[str, str]] = ()
    file: str | None = None  # the scenario file


def _text(value: object) -> str:
    """The text with each character XML cannot hold written as Python writes it: \\x1b, \\ud800, \\ufffe."""
    return _NOT_XML.sub(lambda m: _escaped(ord(m.group())), str(value))


def _escaped(code: int) -> str:
    return f"\\x{code:02x}" if code < 0x100 else (f"\\u{code:04x}" if code < 0x10000 else f"\\U{code:08x}")


def _value(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (list, tuple)):
        return json.dumps(value)
    return str(value)


def flatten(mapping: Mapping, prefix: str = "") -> list[tuple[str, str]]:
    """(dotted name, text) of every value in a nested mapping, in its order; None values are left out."""
    out: list[tuple[str, str]] = []
    for key, value in mapping.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out += flatten(value, f"{name}.")
        elif value is not None:
            out.append((name, _value(value)))
    return out


def _seconds(t: float) -> str:
    return f"{max(0.0, t):.3f}"  # the schema's time: digits, at most three decimals


def _counts(cases: Iterable[Case]) -> dict[str, str]:
    cases = list(cases)
    return {"tests": str(len(cases)), "failures": str(sum(c.failure is not None for c in cases)), "errors": "0",
            "skipped": str(sum(c.skipped for c in cases)), "time": _seconds(sum(c.time_s for c in cases))}


def report_xml(name: str, suites: Sequence[Suite], timestamp: float | None = None) -> bytes:
    """The whole report as UTF-8 XML; timestamp: the Unix time the run started (default: now)."""
    stamp = time.strftime("%Y-%m-%dT%H:%M:%S", time.localtime(time.time() if timestamp is None else timestamp))
    root = ET.Element("testsuites", name=_text(name))
    every = [c for s in suites for c in s.cases]
    root.attrib.update({k: v for k, v in _counts(every).items() if k != "skipped"})
    for suite in suites:
        node = ET.SubElement(root, "testsuite", name=_text(suite.name), **_counts(suite.cases), timestamp=stamp)
        if suite.file:
            node.set("file", _text(suite.file))
        if suite.properties:
            props = ET.SubElement(node, "properties")
            for key, value in suite.properties:
                ET.SubElement(props, "property", name=_text(key), value=_text(value))
        for case in suite.cases:
            tc = ET.SubElement(node, "testcase", name=_text(case.name), classname=_text(case.classname),
                               time=_seconds(case.time_s))
            if case.skipped:
                ET.SubElement(tc, "skipped", message=_text(case.message or "not run"))
            elif case.failure is not None:
                failure = ET.SubElement(tc, "failure", type=_text(case.failure), message=_text(case.message or ""))
                failure.text = _text(f"{case.failure}: {case.message}")
            if case.output:
                ET.SubElement(tc, "system-out").text = _text(case.output)
    ET.indent(root)
    return ET.tostring(root, encoding="utf-8", xml_declaration=True) + b"\n"


def write_report(path: str | os.PathLike, name: str, suites: Sequence[Suite], timestamp: float | None = None) -> None:
    """Write the report whole (`mmsim.output.files.write_atomic`)."""
    data = report_xml(name, suites, timestamp)
    write_atomic(path, lambda f: f.write(data))


# --- the reports of mmsim check and mmsim sweep -----------------------------------------------------------


def scenario_suite(summary: dict, failure: str | None, reason: str | None, check: Mapping, source: str) -> Suite:
    """A checked scenario: its summary (`mmsim.output.summary`) and the check's settings ([check] and the
    flags) as properties, and one case, failed with `failure` and `reason` unless it held."""
    case = Case(summary["scenario"], "mmsim.check", summary["wall_time_s"], failure, reason)
    return Suite(summary["scenario"], [case], flatten(check, "check.") + flatten(summary), source or None)


def not_run_suite(scenario: str, source: str, why: str) -> Suite:
    """A scenario the check did not come to."""
    return Suite(scenario, [Case(scenario, "mmsim.check", 0.0, skipped=True, message=why)], (), source or None)


def _trial_output(row: dict) -> str:
    margin = "n/a" if row["min_margin_m"] is None else f"{1000 * row['min_margin_m']:.1f} mm"
    return (f"seed {row['seed']}, base offset dx {1000 * row['base_dx_m']:+.1f} mm, dy {1000 * row['base_dy_m']:+.1f} mm, "
            f"dyaw {row['base_dyaw_deg']:+.2f} deg, windows {json.dumps(row['windows_s'])} s; "
            f"{row['violations']} violating physics steps, min margin {margin}, "
            f"{100 * row['progress_fraction']:.1f} % of the path in {row['sim_time_s']:.1f} s simulated")


def sweep_suite(payload: dict) -> Suite:
    """A sweep (what `mmsim sweep --out` writes): a case per trial, the totals and the ranges as properties."""
    name = payload["scenario"]
    cases = []
    for row in payload["trials"]:
        v = row["verdict"]
        failed = v["status"] != "ok"
        cases.append((row["index"], Case(f"trial {row['index']}", f"mmsim.sweep.{name}", row["wall_time_s"],
                                         v["status"] if failed else None, v["reason"] if failed else None,
                                         output=_trial_output(row))))
    for index in payload.get("unfinished_trials", ()):  # an interrupted sweep's: skipped, still a case a trial
        cases.append((index, Case(f"trial {index}", f"mmsim.sweep.{name}", 0.0, skipped=True,
                                  message="not run to the end: the sweep was interrupted")))
    cases = [case for _, case in sorted(cases, key=lambda item: item[0])]
    scalars = {k: v for k, v in payload.items() if not isinstance(v, (Mapping, list)) and k != "source"}
    properties = (flatten(scalars) + flatten(payload["aggregate"], "aggregate.") + flatten(payload["sweep"], "sweep.")
                  + [("windows", json.dumps(payload["windows"]))])
    return Suite(f"{name} sweep", cases, properties, payload.get("source") or None)
