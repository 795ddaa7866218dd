"""Planted errors in measuring how the wrist follows its path (mmsim.paths.tracking): the path error's
pruned search dropping a block that holds the nearest segment, by a
large margin or by the rounding's last bits."""

from planted import Plant

TRACKING = "mmsim/paths/tracking.py"
EXACT = "tests/test_path_error.py::test_the_distance_is_the_brute_force_minimum_bit_for_bit"
ROUNDING = "tests/test_path_error.py::test_the_bound_keeps_a_block_whose_ball_the_rounding_puts_beyond_it"

PLANTS = [
    Plant("path error: the bound tightened by 10 %", TRACKING, "    bound += slack\n", "    bound *= 0.9\n", (EXACT,)),
    Plant("path error: only the nearest superblock searched", TRACKING, "    if si.size:\n", "    if False:\n",
          (EXACT,)),
    Plant("path error: the blocks' balls half their radius", TRACKING, "    d -= np.take(g.radius, s, axis=0)\n",
          "    d -= 0.5 * np.take(g.radius, s, axis=0)\n", (EXACT,)),
    Plant("path error: the bound without its slack for the rounding", TRACKING, "    bound += slack\n", "", (ROUNDING,)),
]
