"""Planted errors in the tool's orientation (docs/orientation.md): the wrist's kinematics and inverse, the
orientation law, the wrist's limits, the tool task's geometry, the whole pose's IK, the loader's checks and
the measurement from the simulated tool."""

from planted import Plant

_CONTROL = "tests/test_orientation_control.py"
_TASK = "tests/test_tool_task.py"
_PATHS = "tests/test_tool_paths.py"
_WRIST = "tests/test_wrist.py"

PLANTS = [
    Plant("wrist inverse: q6 with the wrong sign", "mmsim/model/wrist.py",
          "q6 = -(c4 * wx + s4 * wy) / s5", "q6 = (c4 * wx + s4 * wy) / s5",
          (f"{_WRIST}::test_analytic_wrist_inverse_is_the_inverse_away_from_the_singularity",)),
    Plant("wrist axes: z4 mirrored", "mmsim/model/wrist.py",
          "local = np.array([[0.0, s4,", "local = np.array([[0.0, -s4,",
          (f"{_WRIST}::test_rotational_jacobian_matches_mj_jac_site",)),
    Plant("wrist singularity not damped", "mmsim/model/wrist.py",
          "if m >= WRIST_SINGULARITY_TOL:", "if m > 0.0:",
          (f"{_WRIST}::test_near_the_wrist_singularity_the_inverse_is_damped_bounded_and_continuous",)),
    Plant("orientation feedforward not carried into the tool's frame", "mmsim/control/orientation.py",
          "ff = mat_vec(R, mat_t_vec(R_d, (w[0] * s_dot, w[1] * s_dot, w[2] * s_dot)))",
          "ff = (w[0] * s_dot, w[1] * s_dot, w[2] * s_dot)",
          (f"{_CONTROL}::test_the_error_angle_decays_exactly_as_exp_minus_k_O_t_while_the_task_turns",)),
    Plant("orientation gain 10 % high", "mmsim/control/orientation.py", "k = self.k_O", "k = 1.1 * self.k_O",
          (f"{_CONTROL}::test_the_law_turns_the_tool_toward_the_task_at_k_O_times_the_error",)),
    Plant("orientation error in the tool's frame, not the world's", "mmsim/control/orientation.py",
          "e = log_so3(np.array(mat_mul(R_d, tuple(zip(*R)))))", "e = log_so3(np.array(mat_mul(tuple(zip(*R)), R_d)))",
          (f"{_CONTROL}::test_the_law_turns_the_tool_toward_the_task_at_k_O_times_the_error",)),
    Plant("orientation referred to the reference, not to where the tool is", "mmsim/control/orientation.py",
          "sigma = self.parameter(r_A, s, r_Ad, d_Ad)", "sigma = s",
          (f"{_CONTROL}::test_the_shipped_tool_scenarios_track_the_orientation_within_their_bounds[table_wipe]",)),
    Plant("the wrist does not make up the guard's change", "mmsim/control/orientation.py",
          "if change != (0.0, 0.0, 0.0):", "if False:",
          (f"{_CONTROL}::test_the_wrist_makes_up_the_turn_the_guard_takes_from_j1_to_j3",)),
    Plant("wrist rates clipped joint by joint, not scaled together", "mmsim/control/orientation.py",
          "k = self.q_dot_max[i] / abs(x[i])", "k = k",
          (f"{_CONTROL}::test_the_wrist_rates_keep_their_speed_limits_together_and_slow_to_their_stops",)),
    Plant("wrist stops ignored", "mmsim/control/orientation.py",
          "hi = vmax * min(1.0, max(0.0, up) / WRIST_LIMIT_MARGIN_RAD)", "hi = vmax",
          (f"{_CONTROL}::test_the_wrist_rates_keep_their_speed_limits_together_and_slow_to_their_stops",)),
    Plant("analytic pose: the arm's turn not fed forward", "mmsim/control/ik.py",
          "(omega_T[0] - arm[0], omega_T[1] - arm[1], omega_T[2] - arm[2])", "(omega_T[0], omega_T[1], omega_T[2])",
          (f"{_CONTROL}::test_the_analytic_whole_pose_answers_mujocos_jacobians",)),
    Plant("mink pose: the base's yaw not taken off", "mmsim/control/ik_mink.py",
          "w_arm = np.array((omega_T[0], omega_T[1], omega_T[2] - omega_B))",
          "w_arm = np.array((omega_T[0], omega_T[1], omega_T[2]))",
          (f"{_CONTROL}::test_mink_solves_the_whole_pose_as_the_analytic_inverse_does",)),
    Plant("wrist path: second derivative without the centripetal term", "mmsim/paths/tool.py",
          "out[2] = sub(rows[2], add(cross(w1, o), cross(w0, w0o)))", "out[2] = sub(rows[2], cross(w1, o))",
          (f"{_PATHS}::test_the_wrist_path_is_the_tool_path_minus_the_turned_offset_with_exact_derivatives",)),
    Plant("keyframes at rest at every keyframe", "mmsim/paths/orientation.py",
          "[0.5 * (delta[i - 1] / h[i - 1] + delta[i] / h[i])", "[0.0 * (delta[i - 1] / h[i - 1] + delta[i] / h[i])",
          (f"{_PATHS}::test_keyframes_pass_through_their_orientations_with_a_continuous_angular_velocity",)),
    Plant("tangent frame's x toward the ceiling", "mmsim/paths/orientation.py",
          "a = (t[2] * t[0], t[2] * t[1], t[2] * t[2] - 1.0)", "a = (-t[2] * t[0], -t[2] * t[1], 1.0 - t[2] * t[2])",
          (f"{_PATHS}::test_tangent_and_normal_frames_are_what_they_say",)),
    Plant("loader lets k_O ctrl_dt reach 1", "mmsim/scenario/tool_table.py",
          "if k_O * rates.ctrl_dt >= 1.0:", "if k_O * rates.ctrl_dt >= 2.0:",
          (f"{_TASK}::test_rejections_name_the_field[k_O_too_fast]",)),
    Plant("loader's wrist check skips j5", "mmsim/scenario/tool_feasibility.py",
          "for j in (4, 3, 5):", "for j in (3, 5):",
          (f"{_TASK}::test_rejections_name_the_field[tool_axis_away_from_the_forearm]",)),
    Plant("the runner records the wrist centre's frame as the tool's", "mmsim/model/robot.py",
          'objtype=mujoco.mjtObj.mjOBJ_SITE, objname="gripper")',
          'objtype=mujoco.mjtObj.mjOBJ_SITE, objname="wrist_center")',
          (f"{_TASK}::test_the_errors_are_measured_from_the_simulated_tool_at_the_point_of_the_path_where_it_is",)),
]
