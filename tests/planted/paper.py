"""Planted errors in the paper's controller and its claims: the base and reference laws, the coordination,
the planner, the errata `printed` keeps, the height-dependent band, S_BA's printed jump, and the scenario
transform behind the world-frame claim (docs/paper.md, sections 3 and 4)."""

from planted import Plant

PAPER = "mmsim/control/paper.py"
COORDINATED = "mmsim/control/coordinated.py"
COORDINATION = "mmsim/control/coordination.py"
CLAIMS = "tests/test_paper_claims.py"
CONTROLLER = "tests/test_controller.py"
OPEN = "tests/test_open_claims.py"
TRANSFORM = "tests/test_transform.py"

PLANTS = [
    # The four the issue found uncaught.
    Plant("k_B x 1.10 in the base law", PAPER,
          "omega_B = g.k_B * dtheta_B + self.theta_Bd_rate(",
          "omega_B = 1.1 * g.k_B * dtheta_B + self.theta_Bd_rate(",
          (f"{CLAIMS}::test_eq_10_the_heading_error_decays_at_k_B_where_omega_is_not_saturated",)),
    Plant("printed with C1 and C7 corrected", COORDINATED,
          "PRINTED = Errata(heading_law=True, theta_Ar=True, S_AB_sign=True, calibration=True, band_formula=True)",
          "PRINTED = Errata(heading_law=False, theta_Ar=True, S_AB_sign=True, calibration=False, band_formula=True)",
          (f"{CONTROLLER}::test_printed_is_the_algorithm_as_printed",)),
    Plant("v_B gain x 0.9 in the base law", PAPER,
          "v_B = g.gamma * c.rho_B * math.cos(dtheta_B)\n        if self.printed_heading:",
          "v_B = 0.9 * g.gamma * c.rho_B * math.cos(dtheta_B)\n        if self.printed_heading:",
          (f"{CLAIMS}::test_eq_12_bounds_rho_B_with_the_observed_S_BA_and_the_halved_constant",)),
    Plant("planner heads the base reference along swapped axes, telemetry unaware", COORDINATED,
          "dp_B, dq_B = g.v_B0 * math.cos(theta_Br), g.v_B0 * math.sin(theta_Br)  # eq. (13)",
          "dp_B, dq_B = g.v_B0 * math.sin(theta_Br), g.v_B0 * math.cos(theta_Br)  # eq. (13)",
          (f"{CLAIMS}::test_under_the_planner_cos_Delta_r_minus_theta_Br_is_minus_one",)),
    Plant("rho_r_dot's base term drops its cosine", COORDINATION,
          "return speed_B * cos_base * s_B_dot, -speed_A * cos_arm * s_A_dot",
          "return -speed_B * s_B_dot, -speed_A * cos_arm * s_A_dot",
          (f"{CLAIMS}::test_under_the_planner_cos_Delta_r_minus_theta_Br_is_minus_one",
           "tests/test_coordination.py::test_rho_r_rate_terms_match_finite_differences")),
    # Others of the same parts.
    Plant("theta_Bd_dot with the wrong sign", PAPER,
          "return (dx * dy_dot - dy * dx_dot) / (rho_B * rho_B + THETA_BD_RATE_EPS_M**2)",
          "return (dy * dx_dot - dx * dy_dot) / (rho_B * rho_B + THETA_BD_RATE_EPS_M**2)",
          (f"{CLAIMS}::test_eq_10_the_heading_error_decays_at_k_B_where_omega_is_not_saturated",)),
    Plant("the printed heading law does not wrap", PAPER,
          "return math.remainder(self.theta_Bd - theta_B, 2.0 * math.pi)",
          "return (self.theta_Bd - theta_B) if self.printed_heading else math.remainder(self.theta_Bd - theta_B, "
          "2.0 * math.pi)",
          (f"{CONTROLLER}::test_both_heading_laws_wrap_dtheta_B",)),
    Plant("S_AB without its exponential's R_min", COORDINATION,
          "term = sgn(cos_arm) * math.exp(mu_A * (R_min - rho_r))",
          "term = sgn(cos_arm) * math.exp(-mu_A * rho_r)",
          (f"{CLAIMS}::test_S_AB_pushes_the_references_apart_near_R_min_and_does_not_make_the_gripper_reference_wait",)),
    Plant("the height band from the deck instead of the shoulder", COORDINATED,
          "self.geometry.shoulder_height_m)\n",
          "self.geometry.shoulder_height_m - 0.6718)\n",
          (f"{CONTROLLER}::test_the_height_band_follows_the_gripper_reference",
           f"{OPEN}::test_the_papers_band_is_the_projected_workspace_at_the_gripper_references_height")),
    Plant("the height band without the singular cylinder", COORDINATION,
          "return max(r_cylinder, math.sqrt(max(0.0, P_lo * P_lo - dz2))), R_max",
          "return math.sqrt(max(0.0, P_lo * P_lo - dz2)), R_max",
          ("tests/test_coordination.py::test_height_band_is_the_projected_workspace",)),
    Plant("printed ignores S_BA_jump", PAPER,
          "return self.errata_kept._replace(S_BA_jump=setup.scenario.printed.S_BA_jump)",
          "return self.errata_kept",
          (f"{CONTROLLER}::test_only_printed_takes_S_BA_jump", f"{OPEN}::test_the_printed_S_BA_jumps_on_base_stuck")),
    Plant("S_BA_jump reaches every controller", COORDINATED,
          "width = 0.0 if self.errata.S_BA_jump else g.coordination_width",
          "width = 0.0 if self.errata.S_BA_jump or self.setup.scenario.printed.S_BA_jump else g.coordination_width",
          (f"{CONTROLLER}::test_only_printed_takes_S_BA_jump",)),
    Plant("a mirrored start keeps joint 1", "mmsim/scenario/transform.py",
          "q1 = math.remainder(2.0 * math.atan2(geometry.d3, rho) - q[0], 2.0 * math.pi)",
          "q1 = -q[0]",
          (f"{TRANSFORM}::test_a_mirrored_start_puts_the_wrist_at_its_mirror_image",
           f"{TRANSFORM}::test_the_paper_controller_does_not_depend_on_the_world_frame")),
    Plant("a transformed path keeps its derivatives unturned", "mmsim/paths/transformed.py",
          "        for row in range(3):",
          "        for row in range(1):",
          (f"{TRANSFORM}::test_a_transformed_path_is_the_moved_path",
           f"{TRANSFORM}::test_the_paper_controller_does_not_depend_on_the_world_frame")),
    Plant("a mirrored push keeps its force", "mmsim/scenario/transform.py",
          "d = dataclasses.replace(d, force=(*motion.vector(d.force[0], d.force[1]), d.force[2]))",
          "d = dataclasses.replace(d, force=d.force)",
          (f"{TRANSFORM}::test_transform_scenario_moves_everything_that_lies_on_the_floor",)),
]
