import functools
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


@functools.lru_cache(maxsize=None)
def chain(modes, gravity=True):
    from flexlink.codegen.chain import Topology, chain_model
    return chain_model(Topology(tuple(modes), gravity))


@functools.lru_cache(maxsize=None)
def brute(modes, gravity=True):
    from flexlink.codegen.brute_force import brute_force_chain
    from flexlink.codegen.chain import Topology
    return brute_force_chain(Topology(tuple(modes), gravity))


def random_arm(rng, modes, gravity=9.81, damping=False, **kw):
    """A physically sensible random arm (positive lengths, masses, stiffness; tip bodies; hubs)."""
    from flexlink.runtime.model.arm import Arm, Link
    links = []
    for n in modes:
        links.append(Link(length=0.3 + 0.7 * rng.random(), mass_per_length=0.2 + rng.random(),
                          EI=0.5 + 20 * rng.random(), modes=n, tip_mass=0.05 + rng.random(),
                          tip_inertia=0.01 * rng.random(), hub_inertia=0.01 * rng.random(),
                          joint_damping=0.2 * rng.random() if damping else 0.0,
                          damping_ratio=0.05 * rng.random() if damping else 0.0, **kw))
    return Arm(links, gravity=gravity, hub_inertia=0.01 * rng.random())


@pytest.fixture
def rng():
    return np.random.default_rng(20261214)


# `make test-fast` (-m "not slow") is the edit-and-check loop: it leaves out every test marked slow
# where it is defined, and these, which took 1.5 s or more each in a warm-cache run of the not-slow
# set (`pytest -m "not slow" --durations=0`, 2026-12-15; 531 s in all, 81 s without them).  `make test`
# and CI run everything.
SLOW_IN_FAST_LOOP = {
    'tests/test_optimize_oracle.py::test_minimum_time_with_radau',  # 5.6 s (added session 5)
    'tests/test_cli.py::test_tip_deflection_columns_use_each_shapes_tip_value',  # 5 s (added session 5)
    'tests/test_chain.py::test_numeric_equality_random_states[modes0]',  # 2.7 s
    'tests/test_chain.py::test_numeric_equality_random_states[modes1]',  # 4.1 s
    'tests/test_cli.py::test_simulate_writes_the_output_contract',  # 2.1 s
    'tests/test_compiled.py::test_c_loop_rk4_matches_numeric_path[ch2_ex1]',  # 2.0 s
    'tests/test_compiled.py::test_c_loop_rk4_matches_numeric_path[ch2_ex3]',  # 1.5 s
    'tests/test_compiled.py::test_c_loop_table_input_and_adaptive',  # 48.0 s
    'tests/test_compiled.py::test_concurrent_builds_share_one_library',  # 3.0 s
    'tests/test_compiled.py::test_generated_c_equals_numeric_path[r1_n2]',  # 14.4 s
    'tests/test_compiled.py::test_generated_c_equals_numeric_path[r2_n0-2]',  # 1.8 s
    'tests/test_compiled.py::test_new_mode_count_is_derived_and_built',  # 2.9 s
    'tests/test_docs.py::test_init_template_parses_and_runs',  # 2.8 s
    'tests/test_examples.py::test_casadi_opti',  # 1.9 s
    'tests/test_examples.py::test_lqr_solve_ivp',  # 2.2 s
    'tests/test_examples.py::test_own_arm',  # 2.6 s
    'tests/test_fe.py::test_ch2_ex3_model_and_fe_agree_to_the_thesis_order',  # 7.0 s
    'tests/test_fe.py::test_missing_extra_is_a_one_line_message',  # 1.7 s
    'tests/test_fe.py::test_stiff_fe_arm_follows_the_rigid_path',  # 83.3 s
    'tests/test_fuzz.py::test_cli_fuzz_subprocess',  # 10.2 s
    'tests/test_fuzz.py::test_parser_fuzz',  # 4.5 s
    'tests/test_generated.py::test_generated_is_current',  # 7.0 s
    'tests/test_imc.py::test_generated_c_loop_equals_the_numeric_path_loop[imc]',  # 15.4 s
    'tests/test_imc.py::test_generated_c_loop_equals_the_numeric_path_loop[rlc]',  # 13.3 s
    'tests/test_imc.py::test_imc_beats_rlc_on_chapter_4_example_1',  # 5.4 s
    'tests/test_imc.py::test_scheduled_two_link_loop_equals_the_numpy_twin',  # 4.6 s
    'tests/test_inversion.py::test_closed_loop_final_error_on_the_linear_plant[1-None]',  # 4.9 s
    'tests/test_inversion.py::test_closed_loop_final_error_on_the_linear_plant[3-None]',  # 2.8 s
    'tests/test_inversion.py::test_feedforward_alone_reproduces_the_redefined_output',  # 22.7 s
    'tests/test_inversion.py::test_pulse_width_control_removes_the_error_the_pd_leaves_against_friction',  # 6.1 s
    'tests/test_inversion.py::test_torque_continuous_and_bounded[1]',  # 1.6 s
    'tests/test_optimize.py::test_effort_plan_is_followed_by_the_plant',  # 11.3 s
    'tests/test_optimize.py::test_failed_solve_exits_1_with_the_status_and_the_best_iterate',  # 1.6 s
    'tests/test_optimize_constraints.py::test_end_effector_path_tolerance_holds_on_the_replay',  # 2.1 s
    'tests/test_optimize_constraints.py::test_gravity_and_initial_pose',  # 3.6 s
    'tests/test_optimize_constraints.py::test_radau_collocation_plan_is_followed_and_keeps_its_bounds',  # 1.8 s
    'tests/test_physics.py::test_energy_conserved_without_torque_or_damping[modes1-9.81]',  # 4.0 s
    'tests/test_physics.py::test_mdot_minus_2c_is_skew[modes1]',  # 2.0 s
    'tests/test_physics.py::test_stiff_arm_follows_the_rigid_arm',  # 15.8 s
    'tests/test_redefinition_c_plant.py::test_redefinition_on_the_nonlinear_c_plant_equals_the_numeric_plant',  # 2.7 s
    'tests/test_reports.py::test_report_regenerates_byte_for_byte[ch3.md-reproduce_ch3.py]',  # 12.4 s
    'tests/test_safety.py::test_blowup_message_names_time_coordinates_and_step',  # 1.6 s
    'tests/test_safety.py::test_concurrent_runs_on_one_out_do_not_interleave',  # 2.7 s
    'tests/test_safety.py::test_eight_concurrent_builders_derive_once',  # 5.4 s
    'tests/test_safety.py::test_frequencies_and_zeros_validate_input',  # 2.9 s
    'tests/test_safety.py::test_no_compiler',  # 3.3 s
    'tests/test_safety.py::test_out_checked_before_any_work',  # 2.8 s
    'tests/test_safety.py::test_sigint_while_writing_keeps_the_previous_output',  # 2.0 s
    'tests/test_safety.py::test_sigint_while_writing_leaves_no_output',  # 2.9 s
    'tests/test_safety.py::test_unusable_cache_one_line_or_numeric_fallback',  # 3.9 s
    'tests/test_scalable.py::test_a_six_link_scenario_runs_on_the_scalable_path_and_says_so',  # 3.3 s
    'tests/test_scalable.py::test_scalable_casadi_graph_of_six_links_equals_its_c',  # 3.1 s
    'tests/test_scalable.py::test_scalable_path_equals_the_numeric_path_many_links[modes0]',  # 2.0 s
    'tests/test_scalable.py::test_scalable_path_equals_the_numeric_path_many_links[modes1]',  # 3.2 s
    'tests/test_scalable.py::test_scalable_path_equals_the_numeric_path_many_links[modes2]',  # 2.3 s
    'tests/test_scalable.py::test_scalable_path_equals_the_symbolic_expansion[r1_n2]',  # 1.9 s
    'tests/test_scalable.py::test_scalable_path_equals_the_symbolic_expansion[r1_n3_gs]',  # 3.9 s
    'tests/test_scalable.py::test_scalable_path_equals_the_symbolic_expansion[r2_n0-2]',  # 1.6 s
    'tests/test_scalable.py::test_scalable_path_equals_the_symbolic_expansion[r2_n1-2_g_gs]',  # 16.3 s
    'tests/test_scalable.py::test_scalable_path_equals_the_symbolic_expansion[r2_n2-2]',  # 1.7 s
    'tests/test_scalable.py::test_scalable_path_equals_the_symbolic_expansion_three_links[modes0]',  # 2.4 s
    'tests/test_scalable.py::test_scalable_path_equals_the_symbolic_expansion_three_links[modes1]',  # 8.5 s
    'tests/test_scalable.py::test_six_link_energy_is_conserved_through_the_c_loop',  # 1.8 s
    'tests/test_slewing.py::test_ch6_table_6_2_t_f_6',  # 2.7 s
    'tests/test_stiffening.py::test_cli_prescribed_run_and_bad_input',  # 3.9 s
    'tests/test_stiffening.py::test_noc_equals_brute_force[modes1-stiff1]',  # 2.2 s
    'tests/test_stiffening.py::test_prescribed_motion_follows_profile_and_integrators_agree',  # 2.3 s
    'tests/test_stiffening.py::test_prescribed_reduced_equations_are_the_full_model',  # 2.2 s
    'tests/test_stiffening.py::test_spin_up_against_fe_bounded',  # 2.0 s
    'tests/test_sweep.py::test_cli_grid_on_two_workers',  # 6.6 s
    'tests/test_sweep.py::test_controller_rows_equal_direct_simulate_and_a_failing_case_is_recorded',  # 8.6 s
}


def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.nodeid in SLOW_IN_FAST_LOOP:
            item.add_marker(pytest.mark.slow)
