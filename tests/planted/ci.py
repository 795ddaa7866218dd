"""Planted errors in mmsim for a user's CI: how a check judges a run (the [check] table, the options in its
place), the pytest plugin, the JUnit reports and `mmsim check`'s closing line."""

from planted import Plant

PLUGIN = "tests/test_pytest_plugin.py"
JUNIT = "tests/test_junit.py"
TABLE = "tests/test_check_table.py"

PLANTS = [
    Plant("an incomplete run holds although completion is required", "mmsim/testing.py",
          'v.status != "ok" and not (v.status == "incomplete" and not check.complete)',
          'v.status != "ok" and not (v.status == "incomplete")',
          (f"{TABLE}::test_judge_holds_a_run_to_the_tables_terms",)),
    Plant("the path-error bound 10 % looser than given", "mmsim/testing.py",
          "if not err[i] <= check.max_path_error_m:", "if not err[i] <= 1.1 * check.max_path_error_m:",
          (f"{TABLE}::test_the_path_error_bound_is_the_wrists_own_distance_from_the_path",)),
    Plant("after_s ignored: the path error counts from the start", "mmsim/testing.py",
          "late = result.t >= check.after_s", "late = result.t >= 0.0",
          (f"{TABLE}::test_judge_holds_a_run_to_the_tables_terms",)),
    Plant("a controller's file in [check] looked for where mmsim runs, not beside the scenario",
          "mmsim/scenario/check_table.py", "os.path.join(os.path.dirname(t.source), module)", "module",
          (f"{TABLE}::test_a_controllers_file_is_found_beside_the_scenario_file",
           f"{JUNIT}::test_check_reports_a_case_a_scenario_with_its_reason_and_numbers")),
    Plant("mmsim check's --controller default overrides the [check] table", "mmsim/cli/__init__.py",
          "    check.set_defaults(controller=None, ik=None)", "    pass",
          (f"{JUNIT}::test_check_reports_a_case_a_scenario_with_its_reason_and_numbers",)),
    Plant("the plugin's options never take the table's place", "mmsim/pytest_plugin.py",
          "check = check_settings(scenario, **self.overrides)", "check = check_settings(scenario)",
          (f"{PLUGIN}::test_the_options_take_the_place_of_the_scenarios_check_table",)),
    Plant("a failing scenario's report is pytest's traceback", "mmsim/pytest_plugin.py",
          "return str(excinfo.value)  # the reason alone", "return super().repr_failure(excinfo, style)  # the reason alone",
          (f"{PLUGIN}::test_each_scenario_file_is_a_test_that_fails_with_the_verdicts_reason_alone",)),
    Plant("the ini file's folders ignored with testpaths", "mmsim/pytest_plugin.py",
          "for path in given if explicit else ini:", "for path in given:",
          (f"{PLUGIN}::test_nothing_is_collected_unless_asked_and_the_ini_option_names_folders",)),
    Plant("a held run's recording kept as an artifact", "mmsim/pytest_plugin.py",
          "            if pending:\n                pending.discard()\n            if outcome.result.interrupted:",
          "            if pending:\n                pending.commit()\n            if outcome.result.interrupted:",
          (f"{PLUGIN}::test_a_scenario_that_does_not_hold_leaves_its_recording_and_plot",)),
    Plant("a JUnit failure typed as a failure, not by how it failed", "mmsim/output/junit.py",
          'failure = ET.SubElement(tc, "failure", type=_text(case.failure),',
          'failure = ET.SubElement(tc, "failure", type="failure",',
          (f"{JUNIT}::test_check_reports_a_case_a_scenario_with_its_reason_and_numbers",)),
    Plant("the check's report without the run's numbers", "mmsim/output/junit.py",
          'flatten(check, "check.") + flatten(summary)', 'flatten(check, "check.")',
          (f"{JUNIT}::test_check_reports_a_case_a_scenario_with_its_reason_and_numbers",)),
    Plant("an interrupted check's report leaves out what it did not run", "mmsim/cli/check_command.py",
          "for sc in scenarios[len(outcomes):]]", "for sc in scenarios[len(scenarios):]]",
          (f"{JUNIT}::test_an_interrupted_check_reports_the_scenarios_it_did_not_run",)),
    Plant("the closing line counts every scenario run as held", "mmsim/cli/check_command.py",
          "n, held = len(names), sum(o.held for o in outcomes)", "n, held = len(names), len(outcomes)",
          (f"{JUNIT}::test_the_closing_line_names_each_scenario_that_did_not_hold",)),
    Plant("an interrupted sweep's report without the trials it did not finish", "mmsim/output/junit.py",
          '    for index in payload.get("unfinished_trials", ()):', "    for index in ():",
          ("tests/test_junit.py::test_an_interrupted_sweep_reports_the_trials_it_did_not_finish_as_skipped",)),
]
