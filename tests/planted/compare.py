"""Planted errors in `mmsim compare` (the rows, their order, the tables, the exit status, the checks before
running, the shared worker pool and the errors that cross it) and in the whole-body mink baseline (its
constraint rows, the unicycle, the band, the speed law)."""

from planted import Plant

WB = "mmsim/control/whole_body_mink.py"
WB_TESTS = "tests/test_whole_body_mink.py"
CMP_TESTS = "tests/test_compare.py"
ROWS = f"{CMP_TESTS}::test_the_rows_are_the_runs_own_measurements_in_the_order_asked"
CLI = f"{CMP_TESTS}::test_the_command_writes_each_format_and_exits_with_the_worst_verdict"

PLANTS = [
    Plant("band row: d(P^2)/dq3 with a sign wrong", WB,
          "dP2_dq3 = 2.0 * (z * u - rho * w)", "dP2_dq3 = 2.0 * (z * u + rho * w)",
          (f"{WB_TESTS}::test_the_band_and_cylinder_rows_are_the_barriers_of_the_simulated_distances",)),
    Plant("cylinder row without its factor 2", WB,
          "G = np.array([[0.0, 2.0 * rho * z, 2.0 * rho * w]])", "G = np.array([[0.0, rho * z, rho * w]])",
          (f"{WB_TESTS}::test_the_band_and_cylinder_rows_are_the_barriers_of_the_simulated_distances",)),
    Plant("band barrier rate doubled", WB,
          "h = self.kappa * dt * np.array([b.P_out", "h = 2 * self.kappa * dt * np.array([b.P_out",
          (f"{WB_TESTS}::test_the_band_and_cylinder_rows_are_the_barriers_of_the_simulated_distances",)),
    Plant("the unicycle's equality left out of the QP", WB,
          "self.constraints = [self.nonholonomic, mink.DofFreezingTask(model, self._frozen)]",
          "self.constraints = [mink.DofFreezingTask(model, self._frozen)]",
          (f"{WB_TESTS}::test_the_command_is_the_solved_motion_with_nothing_lateral",)),
    Plant("the band left out of the QP's limits", WB,
          "mink.VelocityLimit(model, arm_speed), self.unicycle, self.band, self.cylinder]",
          "mink.VelocityLimit(model, arm_speed), self.unicycle, self.cylinder]",
          (f"{WB_TESTS}::test_the_workspace_holds_in_closed_loop",)),
    Plant("relaxed barrier rows dropped instead of held at no worse", WB,
          "np.maximum(h, 0.0) if self.relaxed else h", "np.full_like(h, 1e9) if self.relaxed else h",
          (f"{WB_TESTS}::test_outside_the_band_with_no_way_back_in_one_tick_it_gets_no_worse",)),
    Plant("the base's acceleration not limited", WB,
          "v_lo, v_hi = max(-lim.v_max, v - lim.accel_max * dt), min(lim.v_max, v + lim.accel_max * dt)",
          "v_lo, v_hi = -lim.v_max, lim.v_max",
          (f"{WB_TESTS}::test_the_base_speed_window_follows_the_last_command",)),
    Plant("the reference does not wait for the wrist (eq. 9 without rho_A)", WB,
          "s_A_dot = self.speed_law.eq9(1.0, rho_A,", "s_A_dot = self.speed_law.eq9(1.0, 0.0,",
          (f"{WB_TESTS}::test_the_command_is_the_solved_motion_with_nothing_lateral",)),
    Plant("compare's rows left in the order they ran", "mmsim/compare.py",
          "return [by_task[k] for k in range(len(tasks))]", "return rows", (ROWS,)),
    Plant("a row's series minimum taken as its maximum", "mmsim/compare.py",
          '"P_lo_m": _binned(result.P_step, per_bin_steps, np.minimum)',
          '"P_lo_m": _binned(result.P_step, per_bin_steps, np.maximum)', (ROWS,)),
    Plant("the comparison's verdict is the last run's, not the worst", "mmsim/compare.py",
          "return worst(row_verdict(r) for r in rows)", "return worst(row_verdict(r) for r in rows[-1:])", (CLI,)),
    Plant("a violated cell shows the margin for the excursion", "mmsim/output/compare_table.py",
          "{_mm(row['worst_excursion_m'])} out", "{_mm(row['min_margin_m'])} out",
          (f"{CMP_TESTS}::test_a_cell_gives_the_verdict_and_its_numbers",
           f"{CMP_TESTS}::test_readme_table_has_what_a_run_measures")),
    Plant("--out's format not checked", "mmsim/cli/compare_command.py",
          "        fmt = table_format(args.out)\n", "",
          (f"{CMP_TESTS}::test_bad_input_is_exit_2_with_one_line_before_anything_runs",)),
    Plant("the pool's results stored in the order they finish", "mmsim/parallel.py",
          "results[k] = futures[k].result()  # an exception in the task ends the call here",
          "results[done - 1] = futures[k].result()  # an exception in the task ends the call here",
          (f"{CMP_TESTS}::test_run_parallel_gives_the_results_in_the_tasks_order",
           "tests/test_parallel.py::test_this_process_and_a_worker_process_share_the_tasks_and_the_results_keep_their_order")),
    Plant("mmsim's errors pickle through their __init__", "mmsim/errors.py",
          "return _rebuild, (type(self), self.args), self.__dict__", "return super().__reduce__()",
          ("tests/test_errors.py",)),
]
