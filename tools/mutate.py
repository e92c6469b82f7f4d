"""Print a table of mutations the tests kill; run it before calling a numerical change done.

A mutation smoke test: do the tests notice a small plausible error in the numerics?

Each mutation below is a small change of the C (``fmu_src``) and/or of its numpy twin
(``ngfmu/models``): a sign, a factor 2, a swapped pair of coefficients, a dropped
generated term. One at a time, in a copy of the repository (``.venv``, ``dist``, ``.git``
left out), the script applies the mutation, runs a targeted pytest selection (the FMUs are
rebuilt from the copy's ``fmu_src`` by the tests' session fixture: ``PYTHONPATH`` points to
the copy, so ``ngfmu`` and its ``REPO_ROOT`` resolve there) and ``tools/make_references.py``
on freshly built FMUs, and reports per mutation which test files failed and whether
make_references refused. A mutation that nothing notices "survived".

Not part of the suite (a few minutes: one build and test run per mutation). Run it before
calling a numerical change done:

    .venv/bin/python tools/mutate.py                 # every mutation
    .venv/bin/python tools/mutate.py --list          # names and descriptions
    .venv/bin/python tools/mutate.py swap-w-pair     # some of them

Exit status 0 when every mutation was killed (or survived with the argument it carries, why
no test can or need notice it), 1 when some other survived, 2 on a usage error or when a
mutation no longer applies (its old text is not found exactly once).

Each mutation names the smallest selection of tests that should kill it (TESTS for those
without one) and the session fixture builds only the FMUs it needs. The 52 mutations with a
selection of their own took 57 minutes at a load average of 8-14 on 2 cores (12-210 s
each); the 27 judged by TESTS and make_references take several minutes each (their
baseline alone took 12 minutes there). So it runs on demand, never in CI
(tests/test_tools.py checks only that every mutation still applies to the sources).
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: The tests that judge the numerics: the comparisons with the full model (NGDrift, checked
#: against scipy), the twins, the paper's (4.1)-(4.2) gap and the benchmark's sanity check.
#: Left out on purpose: the derivation-consistency and generated-text checks and the golden
#: files, which a mutation of both implementations can satisfy by regeneration.
TESTS = (
    "tests/test_compensator_vs_full_model.py",
    "tests/test_compensator_fmu.py",
    "tests/test_fmu_accuracy.py",
    "tests/test_paper.py",
    "tests/test_bench.py::test_compensator_cost_driver_runs_every_method",
    "tests/test_harmonics.py::test_ngdrift_with_six_harmonics_matches_scipy_over_30_days",
    "tests/test_harmonics.py::test_compensator_error_order_against_ngdrift",
    "tests/test_model_exchange.py::test_directional_derivatives_agree_with_finite_differences",
)

IGNORED = shutil.ignore_patterns(".venv", ".git", "dist", "out", "__pycache__",
                                 ".pytest_cache", ".ruff_cache", "*.egg-info")

SECOND_TERMS = "fmu_src/core/second_order_terms.c"
SECOND_NUMPY = "ngfmu/models/compensation.py"
FIRST_C = "fmu_src/core/first_approximation.c"
HARMONIC_TERMS = "fmu_src/core/harmonic_terms.c"
HARMONIC_SECOND = "fmu_src/core/harmonic_second.c"
DOP853_TABLEAU = "fmu_src/core/dop853_tableau.h"
DRIFT_FIELD_C = "fmu_src/core/drift_field.c"
NGDRIFT_C = "fmu_src/models/NGDrift/ngdrift.c"
PROPAGATOR = "fmu_src/core/drift_propagator.c"
TAYLOR = "fmu_src/core/drift_taylor.c"
DOP853_STEP = "fmu_src/core/dop853_step.h"
VEHICLE = "fmu_src/core/vehicle_route.c"
JET = "fmu_src/core/taylor_jet.c"
MOVING_COMP = "fmu_src/core/moving_compensation.c"
NOISE = "fmu_src/core/noise.c"
NGDRIFT_NOISE = "fmu_src/models/NGDrift/ngdrift_noise.c"
HARMONIC_FIRST = "fmu_src/core/harmonic_first.c"

# The selections of the mutations below: each the fewest tests that should kill it, so
# that one mutation costs a build and a minute of tests (the C programs and the ctypes
# shims compile only the files they need: no FMU build at all). make_references is left
# out for these: it runs the fixed-base FMUs without noise, which none of them changes.
SEGMENT_PROGRAMS = ("tests/test_drift_segments.py::test_program[plain-test_drift_segments]",)
AZIMUTH_LATE = (
    "tests/test_compensator_fmu.py::test_second_azimuth_read_late_is_the_unwrapped_azimuth",
    "tests/test_fmu_behaviour.py::test_geometry_read_late_equals_geometry_read_every_step",
)
TAYLOR_PROGRAMS = (
    "tests/test_drift_segments.py::test_program[plain-test_drift_taylor]",
    "tests/test_drift_segments.py::test_default_tolerance_meets_1e5_arcsec_on_the_grid",
)
MOVING_NGDRIFT = (
    "tests/test_moving_base.py::test_g_ref_and_force_exponent_scale_the_drift",
    "tests/test_moving_base.py::test_held_table_through_fmpy_agrees_with_scipy",
    "tests/test_moving_base.py::test_quadratic_segments_agree_with_scipy",
)
VEHICLE_TESTS = (
    "tests/test_vehicle.py::test_at_rest_force_is_normal_gravity_along_the_fixed_base_vertical",
    "tests/test_vehicle.py::test_eastward_leg_shows_the_exact_eotvos_change",
    "tests/test_vehicle.py::test_force_agrees_with_second_derivative_of_independent_position",
    "tests/test_vehicle.py::test_route_follows_its_legs_and_stops",
    "tests/test_vehicle.py::test_output_derivatives_agree_with_finite_differences",
)
NAVIGATION_VERTICAL = (
    "tests/test_moving_compensation_c.py::"
    "test_vertical_of_a_steady_loxodrome_is_the_independent_specific_force",
    "tests/test_moving_compensation_c.py::test_wgs84_radii_are_the_textbook_formulas",
)
MOVING_AVERAGING = tuple(
    f"tests/test_moving_compensation_c.py::{name}" for name in (
        "test_moving_methods_with_the_vertical_at_rest_are_the_fixed_base",
        "test_time_rescaling_of_the_vertical_is_a_rescaling_of_the_coefficients",
        "test_second_on_a_varying_vertical_against_scipy"))
NOISE_SHIM = (
    "tests/test_readings.py::test_c_bits_equal_the_twin",
    "tests/test_readings.py::test_c_normals_match_the_twin_and_are_standard_normal",
    "tests/test_readings.py::test_c_readings_match_the_twin",
    "tests/test_readings.py::test_pickoff_axes_are_orthonormal_and_tangent_also_on_the_poles",
    "tests/test_readings.py::test_gauss_markov_has_the_stated_variance_and_correlation_time",
)
MOVING_WITH_DRIFT = ("tests/test_moving_base.py::"
                     "test_moving_base_with_random_drift_is_the_fixed_base_with_it")
NOISE_FMU = (
    "tests/test_readings.py::test_one_hundred_thousand_readings_have_the_stated_statistics",
    "tests/test_readings.py::test_random_drift_is_the_twin_perturbation_integrated_piecewise",
)
HARMONIC_SHIM = (
    "tests/test_harmonics.py::test_c_first_approximation_matches_the_numpy_twin",
    "tests/test_harmonics.py::test_c_improved_first_approximation_matches_the_numpy_twin",
    "tests/test_harmonics.py::test_c_second_with_harmonics_matches_the_numpy_twin",
    "tests/test_harmonics.py::test_c_second_rates_with_six_harmonics_match_the_numpy_spectral_averaging",
    "tests/test_harmonics.py::test_c_earth_terms_with_six_harmonics_match_the_numpy_spectral_averaging",
)

#: The FMUs each selected test needs: the session fixture builds only those (a third of
#: the time of all of them). A test not listed here gets every FMU.
FMUS_NEEDED: dict[str, tuple[str, ...]] = {
    AZIMUTH_LATE[0]: ("NGCompensator",),
    AZIMUTH_LATE[1]: ("NGDrift",),
    **dict.fromkeys((*MOVING_NGDRIFT, *NOISE_FMU,
                     "tests/test_moving_base.py::test_derivatives_hold_for_one_step_only",
                     MOVING_WITH_DRIFT),
                    ("NGDrift",)),
    **dict.fromkeys((*VEHICLE_TESTS,
                     "tests/test_vehicle.py::"
                     "test_a_half_turn_to_port_of_the_heading_goes_to_starboard"),
                    ("NGVehicle",)),
    **dict.fromkeys((*SEGMENT_PROGRAMS, *TAYLOR_PROGRAMS, *NAVIGATION_VERTICAL, *MOVING_AVERAGING,
                     *NOISE_SHIM,
                     *HARMONIC_SHIM),
                    ()),
}


@dataclass(frozen=True)
class Mutation:
    """Edits (file relative to the repository, exact old text, new text) applied together.

    ``tests``: the smallest pytest selection that should kill the mutation (empty: TESTS);
    ``references``: whether tools/make_references.py (the fixed-base FMUs' references) is
    run on it too."""

    name: str
    description: str
    edits: tuple[tuple[str, str, str], ...]
    tests: tuple[str, ...] = ()
    references: bool = True
    survives: str = ""
    """Why the tests let it through (equivalent, or below every accuracy the product
    promises); empty for a mutation that must be killed."""


MUTATIONS: tuple[Mutation, ...] = (
    Mutation("swap-w-pair",
             "W: 3 m11 m22 + m12 m21 -> m11 m22 + 3 m12 m21, in the C and the numpy",
             ((SECOND_TERMS, "const double t6 = 6*m11*t0;", "const double t6 = 2*m11*t0;"),
              (SECOND_TERMS, "const double t7 = 2*K3*m12;", "const double t7 = 6*K3*m12;"),
              (SECOND_NUMPY, "(3 * m11 * m22 + m12 * m21)", "(m11 * m22 + 3 * m12 * m21)"))),
    Mutation("swap-w-pair-c", "the same swap in the C only",
             ((SECOND_TERMS, "const double t6 = 6*m11*t0;", "const double t6 = 2*m11*t0;"),
              (SECOND_TERMS, "const double t7 = 2*K3*m12;", "const double t7 = 6*K3*m12;"))),
    Mutation("swap-w-pair-numpy", "the same swap in the numpy only",
             ((SECOND_NUMPY, "(3 * m11 * m22 + m12 * m21)", "(m11 * m22 + 3 * m12 * m21)"),)),
    Mutation("sign-w-first-order",
             "W: first-order term m21 sin(phi) -> -m21 sin(phi), C and numpy",
             ((SECOND_TERMS, "t1*t7 + t1 + (51.0/4.0)", "t1*t7 - t1 + (51.0/4.0)"),
              (SECOND_NUMPY, "w = (m21 * s - m22", "w = (-m21 * s - m22"))),
    Mutation("sign-omega-m11m11",
             "Omega: cos^2(phi) (m21^2 - m11^2)/2 -> (m21^2 + m11^2)/2 (the secular term of "
             "(4.1)), C and numpy",
             ((SECOND_TERMS, "+ t2*t8 - t2 +", "- t2*t8 + t2 +"),
              (SECOND_NUMPY, "(m21 * m21 - m11 * m11) / 2", "(m21 * m21 + m11 * m11) / 2"))),
    Mutation("sign-omega-m12m12-term",
             "Omega: m12^2 cos^2(phi) (3 mu^2 - 1 + 9 s^2 - ...)/4 with +1 for -1, C and numpy",
             ((SECOND_TERMS, "(5.0/2.0)*t3*t8 - 1.0/4.0*t3", "2*t3*t8 + 1.0/4.0*t3"),
              (SECOND_NUMPY, "(3 * mu * mu - 1 + 9 * s * s", "(3 * mu * mu + 1 + 9 * s * s"))),
    Mutation("drop-generated-omega-term",
             "Omega (generated C): the term (5/2) m12^2 sin^2(phi) dropped",
             ((SECOND_TERMS, " + (5.0/2.0)*t3*t8", ""),)),
    Mutation("sign-u1-c", "U~1 (generated C): the first-order m21 in c[5] negated",
             ((SECOND_TERMS, "const double t33 = m21 + 2*t32;",
               "const double t33 = -m21 + 2*t32;"),)),
    Mutation("sign-u1-numpy", "U1 (numpy): k + U1 -> k - U1",
             ((SECOND_NUMPY, "return _normalize(k + u1 + (u2",
               "return _normalize(k - u1 + (u2"),)),
    Mutation("u2-coefficient-factor-2-c",
             "U~2 (generated C): 5 m11 m22 cos^2(phi) in c[14] -> 10 m11 m22 cos^2(phi)",
             ((SECOND_TERMS, "c[14] = cphi*(5*m11*m22*t1", "c[14] = cphi*(10*m11*m22*t1"),)),
    Mutation("u2-factor-2-numpy", "U2 (numpy): the whole second-order periodic term doubled",
             ((SECOND_NUMPY, "u2 = _eval_antiderivative(sp_[\"c2\"]",
               "u2 = 2.0 * _eval_antiderivative(sp_[\"c2\"]"),)),
    Mutation("one-inversion-step-c",
             "method 3 (C): the inversion k0 -> K0 stops after one fixed-point step",
             (("fmu_src/core/second_approximation.c", "#define SA_INVERSION_MAX_ITER 100",
               "#define SA_INVERSION_MAX_ITER 1"),)),
    Mutation("swap-first-sigma-pair",
             "(3.1): f1sigma = m12 sin(phi), f2sigma = m11 q (m11 and m12 swapped), C and numpy",
             ((FIRST_C, "fa->f1sigma = p->m11 * s;\n    fa->f2sigma = p->m12 * q;",
               "fa->f1sigma = p->m12 * s;\n    fa->f2sigma = p->m11 * q;"),
              (SECOND_NUMPY, "return p.m21 * s, p.m22 * q, p.m11 * s, p.m12 * q",
               "return p.m21 * s, p.m22 * q, p.m12 * s, p.m11 * q"))),
    Mutation("swap-first-mu-pair",
             "(3.1): f1mu = m22 sin(phi), f2mu = m21 q (m21 and m22 swapped), C and numpy",
             ((FIRST_C, "fa->f1mu = p->m21 * s;\n    fa->f2mu = p->m22 * q;",
               "fa->f1mu = p->m22 * s;\n    fa->f2mu = p->m21 * q;"),
              (SECOND_NUMPY, "return p.m21 * s, p.m22 * q, p.m11 * s, p.m12 * q",
               "return p.m22 * s, p.m21 * q, p.m11 * s, p.m12 * q"))),
    Mutation("sign-improved-u-m21",
             "(3.2)/(3.4) u: - m21 mu nu cos(phi) s1 -> +, C and numpy",
             ((FIRST_C, "- m21 * mb * nb * c * s1 +", "+ m21 * mb * nb * c * s1 +"),
              (SECOND_NUMPY, "- p.m21 * mb * nb * c * s1", "+ p.m21 * mb * nb * c * s1"))),
    Mutation("sign-improved-v-m11",
             "(3.2)/(3.4) v: - m11 mu/nu cos(phi) s1 -> +, C and numpy",
             ((FIRST_C, "v = (-m11 * mb * inv_nu * c * s1", "v = (m11 * mb * inv_nu * c * s1"),
              (SECOND_NUMPY, "v = (-p.m11 * mb * inv_nu * c * s1",
               "v = (p.m11 * mb * inv_nu * c * s1"))),
    Mutation("factor-2-improved-v-m22",
             "(3.2)/(3.4) v: m22 cos^2(phi) c2 -> 2 m22 cos^2(phi) c2, C and numpy",
             ((FIRST_C, "s2p * c1 + c2p * c2));", "s2p * c1 + 2.0 * c2p * c2));"),
              (SECOND_NUMPY, "s2p * c1 + c2p * c2))", "s2p * c1 + 2.0 * c2p * c2))"))),
    Mutation("dop853-b-weight",
             "DOP853 (C): the 8th-order weight b1 changed in its 4th digit",
             ((DOP853_TABLEAU, "dop853_B[12] = {\n    5.4293734116568765e-02,",
               "dop853_B[12] = {\n    5.4303734116568765e-02,"),)),
    Mutation("dop853-error-weight",
             "DOP853 (C): the error-estimator weight E5[5] negated (wrong step control)",
             ((DOP853_TABLEAU, "0.0000000000000000e+00, -1.2251564463762044e+00,",
               "0.0000000000000000e+00, 1.2251564463762044e+00,"),)),
    Mutation("drift-field-sign-m22",
             "the full model (C drift field): m21 - 2 m22 cos(gamma) -> m21 + 2 m22 cos(gamma)",
             (("fmu_src/core/drift_field.h", "field->m21 - 2.0 * field->m22 * c",
               "field->m21 + 2.0 * field->m22 * c"),)),
    Mutation("drift-field-two-harmonics-only",
             "the full model keeps the two-harmonic formula whatever the higher harmonics",
             (("fmu_src/core/drift_field.h", "if (field->n_harmonics <= 2) {",
               "if (field->n_harmonics <= DRIFT_HARMONICS) {"),)),
    Mutation("chebyshev-powers-sign",
             "A, B in powers of c: U_j = 2c U_{j-1} - U_{j-2} -> + U_{j-2}",
             (("fmu_src/core/drift_field.c",
               "u[j][k] = (k > 0 ? 2.0 * u[j - 1][k - 1] : 0.0) - u[j - 2][k];",
               "u[j][k] = (k > 0 ? 2.0 * u[j - 1][k - 1] : 0.0) + u[j - 2][k];"),)),
    Mutation("drop-generated-torque-m16-term",
             "method 3 with harmonics (generated torque, C): a term of m16 dropped",
             ((HARMONIC_TERMS, "const double t102 = m1[3]*t55 - 32*m1[5]*t54;",
               "const double t102 = m1[3]*t55;"),)),
    Mutation("sign-generated-torque-m24-term",
             "method 3 with harmonics (generated torque, C): a term of m24 negated",
             ((HARMONIC_TERMS, "const double t8 = -m2[3]*t6 + m2[5]*t7 + 2*t5;",
               "const double t8 = m2[3]*t6 + m2[5]*t7 + 2*t5;"),)),
    Mutation("sign-second-harmonic-du1-a1",
             "method 3 with harmonics (construction, C): I = Dm U1 + DU1 A1 (sign of DU1 A1)",
             ((HARMONIC_SECOND, "apply_add(&u1, &a1, -1.0, e, index, &integrand);",
               "apply_add(&u1, &a1, 1.0, e, index, &integrand);"),)),
    Mutation("sign-second-harmonic-u2",
             "method 3 with harmonics (construction, C): U2 = -I/(i n)",
             ((HARMONIC_SECOND, "double ur = xi / n, ui = -xr / n;",
               "double ur = -xi / n, ui = xr / n;"),)),
    Mutation("jacobian-chebyshev-derivative",
             "the Jacobian's U_{j+1}' = 2 U_j + 2c U_j' - U_{j-1}' loses the factor 2 of U_j",
             (("fmu_src/core/drift_jacobian.c", "du_next = 2.0 * u + 2.0 * c * du - du_prev",
               "du_next = u + 2.0 * c * du - du_prev"),)),
    # ---- the continuous azimuth: turns counted at every step, the atan2 when it is read
    Mutation("anchor-crossing-sign",
             "azimuth anchor: a counterclockwise crossing of the branch cut counted as -1",
             (("fmu_src/core/drift_field.c", "if (a_upper && cross > 0) return 1.0;",
               "if (a_upper && cross > 0) return -1.0;"),),
             AZIMUTH_LATE, False),
    Mutation("second-sigma-never-stale",
             "NGCompensator second: sigma_hat not marked stale after a step (the old value read)",
             (("fmu_src/models/NGCompensator/ngcompensator.c",
               "status = second_approximation_axis(&state->second, tau, k, NULL);\n"
               "        state->sigma_stale = 1;",
               "status = second_approximation_axis(&state->second, tau, k, NULL);"),),
             AZIMUTH_LATE[:1], False),
    # ---- the fixed base's Taylor integrator (drift_taylor.c)
    Mutation("taylor-turn-sign",
             "Taylor (two harmonics): the Earth's turn (K_y, -K_x, 0) with x's sign flipped",
             ((TAYLOR, "- b1 * qn[0] + k[1]) * inv;", "- b1 * qn[0] - k[1]) * inv;"),),
             (*TAYLOR_PROGRAMS, "tests/test_fmu_accuracy.py"), False),
    Mutation("taylor-q-dropped",
             "Taylor (two harmonics): b1 (U |K|^2 C - Q) loses Q in its z component",
             ((TAYLOR, "- b0 * pn[2] - b1 * qn[2]) * inv;", "- b0 * pn[2]) * inv;"),),
             (*TAYLOR_PROGRAMS, "tests/test_fmu_accuracy.py"), False),
    Mutation("taylor-harmonics-v-sign",
             "Taylor (more harmonics): V = U |K|^2 - P with P's sign flipped",
             ((TAYLOR, "v[n][i] = (n == 0 ? U[i] * kk : 0.0) - pn[i];",
               "v[n][i] = (n == 0 ? U[i] * kk : 0.0) + pn[i];"),),
             (*TAYLOR_PROGRAMS,
              "tests/test_harmonics.py::test_ngdrift_with_six_harmonics_matches_scipy_over_30_days"),
             False),
    Mutation("taylor-power-term",
             "Taylor (more harmonics): C^(d+1) loses its j = n term",
             ((TAYLOR, "powers[n][d] = partial[d - 1] + powers[n][d - 1] * powers[0][0];",
               "powers[n][d] = partial[d - 1];"),),
             (*TAYLOR_PROGRAMS,
              "tests/test_harmonics.py::test_ngdrift_with_six_harmonics_matches_scipy_over_30_days"),
             False),
    Mutation("taylor-low-order",
             "Taylor: the series degree halved (0.35 ln(1/tol) for 0.7)",
             ((TAYLOR, "ceil(0.7 * -log(tol))", "ceil(0.35 * -log(tol))"),),
             TAYLOR_PROGRAMS, False),
    Mutation("taylor-stop-overshoot",
             "Taylor: a step that reaches the stop ends at t + h, not on the stop",
             ((TAYLOR, "s->t = ends_at_stop ? s->t_stop : s->t + h;", "s->t = s->t + h;"),),
             (*TAYLOR_PROGRAMS, *NOISE_FMU), False,
             survives="equivalent but for ties: h = t_stop - t there, and t + fl(t_stop - t) "
             "rounds back to t_stop, since the subtraction's error is at most half an ulp of "
             "t_stop (no stop of 2000 tried between 0.3 and 0.8 after a step to 0.123456789 "
             "differs); the assignment makes it exact by construction"),
    Mutation("taylor-rotation-sign",
             "Taylor: the Earth-frame axis turned back to the inertial frame by -tau",
             ((TAYLOR, "k[0] = c * K[0] - s * K[1];\n    k[1] = s * K[0] + c * K[1];",
               "k[0] = c * K[0] + s * K[1];\n    k[1] = -s * K[0] + c * K[1];"),),
             (*TAYLOR_PROGRAMS, "tests/test_fmu_accuracy.py"), False),
    Mutation("taylor-step-last-term-ignored",
             "Taylor: the step from the term before last only (the last term's bound dropped)",
             ((TAYLOR, "for (int n = p - 1; n <= p; n++) {", "for (int n = p - 1; n < p; n++) {"),),
             TAYLOR_PROGRAMS, False,
             survives="equivalent on this equation: its terms decay geometrically (the forcing "
             "is a few harmonics of the day), and the bound of the term before last is the "
             "smaller one (the same 218, 213 and 214 steps over 30 days at 1e-9, 1e-12 and "
             "1e-14); the last term's guards a term before last that cancels by chance"),
    # ---- the moving base: n = f/|f|, the scale (|f|/g_ref)^p, the quadratic f of a segment
    Mutation("moving-force-half-f2",
             "moving base: f + f' d + f'' d^2/2 loses the 1/2 of f''",
             ((DRIFT_FIELD_C, "d * (p[1][i] + 0.5 * d * p[2][i])",
               "d * (p[1][i] + d * p[2][i])"),),
             MOVING_NGDRIFT, False),
    Mutation("moving-force-segment-origin",
             "moving base: the polynomial of a segment in tau instead of tau - tau0",
             ((DRIFT_FIELD_C, "const double d = tau - field->force.tau0;",
               "const double d = tau;"),),
             MOVING_NGDRIFT, False),
    Mutation("moving-direction-two-components",
             "moving base: n = f/|f| divides two of the three components (off by one)",
             ((DRIFT_FIELD_C, "for (int i = 0; i < 3; i++) n[i] /= r;",
               "for (int i = 0; i < 2; i++) n[i] /= r;"),),
             MOVING_NGDRIFT, False),
    Mutation("moving-scale-inverted",
             "moving base: the scale (g_ref/|f|)^p instead of (|f|/g_ref)^p",
             ((DRIFT_FIELD_C, "const double ratio = r / field->force.g_ref;",
               "const double ratio = field->force.g_ref / r;"),),
             MOVING_NGDRIFT, False),
    Mutation("moving-scale-dropped-p1",
             "moving base: the fast path of p = 1 drops the scale (1 instead of |f|/g_ref)",
             ((DRIFT_FIELD_C, "field->force.exponent == 1.0 ? ratio :",
               "field->force.exponent == 1.0 ? 1.0 :"),),
             MOVING_NGDRIFT, False),
    Mutation("moving-cross-product-swap",
             "moving base: (up x k)_z = up_x k_y - up_y k_x with the operands swapped",
             ((DRIFT_FIELD_C, "up[0] * k[1] - up[1] * k[0]};", "up[1] * k[0] - up[0] * k[1]};"),),
             MOVING_NGDRIFT, False),
    Mutation("moving-second-derivative-rate",
             "moving base (NGDrift): f'' per tau as f''/U instead of f''/U^2",
             ((PROPAGATOR, "poly[2][i] = s->rate[1][i] / (rate * rate);",
               "poly[2][i] = s->rate[1][i] / rate;"),),
             MOVING_NGDRIFT, False),
    Mutation("moving-derivatives-kept",
             "moving base (NGDrift): the input derivatives are kept after their step",
             ((NGDRIFT_C, "state->force_rate[0][i] = state->force_rate[1][i] = 0.0;", ""),),
             ("tests/test_moving_base.py::test_derivatives_hold_for_one_step_only",
              *MOVING_NGDRIFT), False),
    # ---- the field segments: the integrator stops at a segment's end, the field changes there
    Mutation("segment-stop-not-clamped",
             "DOP853 (C): a step that would cross t_stop is not shortened to end on it",
             ((DOP853_STEP, "        if (clamped) {\n            t_new = s->t_stop;",
               "        if (0) {\n            t_new = s->t_stop;"),),
             (*SEGMENT_PROGRAMS, *MOVING_NGDRIFT), False),
    Mutation("segment-stale-fsal",
             "field segments: set_field keeps the old field's derivative for the next stage 0",
             ((PROPAGATOR, "dop853_refresh_derivative(&p->ode, drift_rhs, &p->field);", ""),),
             (*SEGMENT_PROGRAMS, *MOVING_NGDRIFT, *NOISE_FMU), False),
    Mutation("segment-field-since-zero",
             "field segments: samples behind the last field change are no longer refused",
             ((PROPAGATOR, "p->field_since = tau;", "p->field_since = 0.0;"),),
             SEGMENT_PROGRAMS, False),
    Mutation("segment-stop-behind-refused",
             "dop853_set_stop: a stop at the current time is ignored (> for >=)",
             (("fmu_src/core/dop853.c", "if (s != NULL && t_stop >= s->t) {",
               "if (s != NULL && t_stop > s->t) {"),),
             (*SEGMENT_PROGRAMS, *MOVING_NGDRIFT, *NOISE_FMU, MOVING_WITH_DRIFT), False),
    # ---- NGVehicle: WGS-84, Somigliana, the loxodrome legs, sea motion, Taylor jets
    Mutation("somigliana-k-decimal",
             "Somigliana's k = 0.00193185265241 with its decimal point one place off",
             ((VEHICLE, "#define GAMMA_K 0.00193185265241", "#define GAMMA_K 0.0193185265241"),),
             VEHICLE_TESTS, False),
    Mutation("gravity-height-m-sign",
             "normal gravity's free-air term: 1 + f + m -> 1 + f - m",
             ((VEHICLE, "jet_constant(1.0 + WGS84_F + GRAVITY_M)",
               "jet_constant(1.0 + WGS84_F - GRAVITY_M)"),),
             VEHICLE_TESTS, False),
    Mutation("loxodrome-meridian-radius",
             "the route ODE: the meridian radius a (1 - e^2)/w^(1/2) instead of /w^(3/2)",
             ((VEHICLE, "(1.0 - WGS84_E2) / (w * sqrt(w));\n    dydt[0]",
               "(1.0 - WGS84_E2) / sqrt(w);\n    dydt[0]"),),
             VEHICLE_TESTS, False),
    Mutation("turn-half-circle-to-port",
             "a turn of exactly +180 degrees taken as -180 (d >= pi for d > pi)",
             ((VEHICLE, "if (d > PI) d -= 2 * PI;", "if (d >= PI) d -= 2 * PI;"),),
             VEHICLE_TESTS, False,
             "equivalent: d = pi becomes -pi, which the next line, d <= -pi, returns to pi"),
    Mutation("turn-minus-half-circle-to-port",
             "a turn of exactly -180 degrees goes to port (d < -pi for d <= -pi)",
             ((VEHICLE, "if (d <= -PI) d += 2 * PI;", "if (d < -PI) d += 2 * PI;"),),
             (*VEHICLE_TESTS,
              "tests/test_vehicle.py::test_a_half_turn_to_port_of_the_heading_goes_to_starboard"),
             False),
    Mutation("route-jet-speed-rate",
             "the route's jets hold the speed (its rate in a manoeuvre dropped)",
             ((VEHICLE, "(t - s->t0), s->speed_rate);\n    const Jet h",
               "(t - s->t0), 0.0);\n    const Jet h"),),
             VEHICLE_TESTS, False),
    Mutation("coriolis-x-sign",
             "the specific force in the Earth frame: a_x - 2U v_y -> a_x + 2U v_y",
             ((VEHICLE, "jet_sub(acc[0], jet_scale(v[1], 2 * u))",
               "jet_add(acc[0], jet_scale(v[1], 2 * u))"),),
             VEHICLE_TESTS, False),
    Mutation("earth-rotation-longitude-sign",
             "the Earth frame to xi: the angle U t + lambda0 instead of U t - lambda0",
             ((VEHICLE, "jet_linear(u * t - p->longitude0, u)",
               "jet_linear(u * t + p->longitude0, u)"),),
             VEHICLE_TESTS, False),
    Mutation("sea-heave-sign",
             "sea motion: the heave added along up instead of down",
             ((VEHICLE, "jet_sub(jet_add(pos.x[a], jet_add(jet_mul(north.x[a], d_north)",
               "jet_add(jet_add(pos.x[a], jet_add(jet_mul(north.x[a], d_north)"),),
             VEHICLE_TESTS, False),
    Mutation("geodetic-newton-height",
             "the geodetic inversion's Newton step divides the north residual by M, not M + h",
             ((VEHICLE, "geo[0].c[k] += dn / (m + h);", "geo[0].c[k] += dn / m;"),),
             VEHICLE_TESTS, False,
             "equivalent: a Jacobian off by h/M (1e-6 for a ship, 2e-3 at 10 km) still "
             "contracts by that factor per iteration to the same root r(geo) = r; the "
             "JET_N + 3 iterations reach it to rounding in every order"),
    Mutation("jet-div-off-by-one",
             "Taylor jets: the quotient's recurrence stops one term short (i < k)",
             ((JET, "for (int i = 1; i <= k; i++) sum -= b.c[i] * q.c[k - i];",
               "for (int i = 1; i < k; i++) sum -= b.c[i] * q.c[k - i];"),),
             VEHICLE_TESTS, False),
    Mutation("jet-cos-sign",
             "Taylor jets: (cos u)' = -u' sin u with the sign lost",
             ((JET, "dc -= i * u.c[i] * s.c[k - i];", "dc += i * u.c[i] * s.c[k - i];"),),
             VEHICLE_TESTS, False),
    Mutation("jet-factorial-off-by-one",
             "Taylor jets: the n-th derivative is n! c_n with the factorial one factor short",
             ((JET, "for (int k = 2; k <= order; k++) factorial *= k;",
               "for (int k = 2; k < order; k++) factorial *= k;"),),
             VEHICLE_TESTS, False),
    # ---- the moving compensator (navigation vertical, averaged equation, re-anchoring)
    Mutation("nav-eotvos-sign",
             "moving compensator: f_up = gamma + 2U cos(phi) v_east (sign of the Eotvos term)",
             ((MOVING_COMP, "gamma - u2 * cl * v_east", "gamma + u2 * cl * v_east"),),
             NAVIGATION_VERTICAL, False),
    Mutation("nav-tilt-east-swap",
             "moving compensator: the east tilt from f_north (swapped operand)",
             ((MOVING_COMP, "*tilt_east = atan2(f_east, f_up);",
               "*tilt_east = atan2(f_north, f_up);"),),
             NAVIGATION_VERTICAL, False),
    Mutation("nav-somigliana-square",
             "moving compensator: Somigliana's k sin(phi) instead of k sin^2(phi)",
             ((MOVING_COMP, "0.00193185265241 * sl * sl)", "0.00193185265241 * sl)"),),
             NAVIGATION_VERTICAL, False),
    Mutation("moving-first-omega-sign",
             "moving compensator (first, improved): Omega = s (m11 sin(phi) + m12 q K3)",
             ((MOVING_COMP, "omega = s * (mc->m[0] * sl - mc->m[1] * q * mu);",
               "omega = s * (mc->m[0] * sl + mc->m[1] * q * mu);"),),
             MOVING_AVERAGING, False),
    Mutation("moving-latitude-rate-sign",
             "moving compensator: the latitude over a step phi - phi' (tau - tau_i)",
             ((MOVING_COMP, "mc->v.latitude + mc->v.latitude_rate * (tau - mc->v.tau)",
               "mc->v.latitude - mc->v.latitude_rate * (tau - mc->v.tau)"),),
             MOVING_AVERAGING, False),
    Mutation("moving-phase-rate-dropped",
             "moving compensator: the vertical's phase advances at U instead of U + lambda'",
             ((MOVING_COMP, "mc->v.phase + mc->v.phase_rate * (tau - mc->v.tau)",
               "mc->v.phase + (tau - mc->v.tau)"),),
             MOVING_AVERAGING, False),
    Mutation("moving-scale-times-rate",
             "moving compensator (second): the coefficients r s m with s times, not over, the "
             "phase rate",
             ((MOVING_COMP, "v->scale / v->phase_rate;\n    for",
               "v->scale * v->phase_rate;\n    for"),),
             MOVING_AVERAGING, False),
    Mutation("moving-reanchor-sign",
             "moving compensator: re-anchoring K - (target - k(K)) instead of K + (target - k(K))",
             ((MOVING_COMP, "next[i] = mc->K[i] + (target[i] - pred[i]);",
               "next[i] = mc->K[i] - (target[i] - pred[i]);"),),
             MOVING_AVERAGING, False),
    # ---- the random drift and the pick-off noise
    Mutation("splitmix-shift",
             "splitmix64 (C): the second xorshift by 28 instead of 27",
             ((NOISE, "z = (z ^ (z >> 27))", "z = (z ^ (z >> 28))"),),
             NOISE_SHIM, False),
    Mutation("counter-stream-swap",
             "the counter-based generator: mix(mix(mix(seed) + counter) + stream) (swapped)",
             ((NOISE, "mix(mix(mix(seed) + stream) + counter)",
               "mix(mix(mix(seed) + counter) + stream)"),),
             NOISE_SHIM, False),
    Mutation("box-muller-u2-counter",
             "Box-Muller: u2 from counter 2n, the one of u1",
             ((NOISE, "noise_bits(seed, stream, 2 * n + 1)", "noise_bits(seed, stream, 2 * n)"),),
             NOISE_SHIM, False),
    Mutation("box-muller-sin",
             "Box-Muller: z1 = r cos(phase), the cosine twice",
             ((NOISE, "z[1] = r * sin(phase);", "z[1] = r * cos(phase);"),),
             NOISE_SHIM, False),
    Mutation("box-muller-u1-zero",
             "Box-Muller: u1 = bits 2^-53 without the + 1 (u1 = 0 possible: log(0))",
             ((NOISE, "(noise_bits(seed, stream, 2 * n) >> 11) + 1)",
               "(noise_bits(seed, stream, 2 * n) >> 11))"),),
             NOISE_SHIM, False),
    Mutation("pickoff-axis-sign",
             "the pick-off axes: e_rho's z component +|k_xy| instead of -|k_xy|",
             ((NOISE, "a1[2] = -s;", "a1[2] = s;"),),
             NOISE_SHIM, False),
    Mutation("pickoff-second-axis",
             "the reading: both noise angles along e_rho (a1 for a2)",
             ((NOISE, "sigma_p * z[1] * a2[i]", "sigma_p * z[1] * a1[i]"),),
             NOISE_SHIM, False),
    Mutation("quantise-sigma-swap",
             "quantisation: sigma = atan2(k_x, k_y) (operands swapped)",
             ((NOISE, "quantise(atan2(k_meas[1], k_meas[0]), resolution)",
               "quantise(atan2(k_meas[0], k_meas[1]), resolution)"),),
             NOISE_SHIM, False),
    Mutation("gauss-markov-drive-factor-2",
             "Gauss-Markov: the drive sigma sqrt(1 - e^(-T/tau_c)) (the 2 of 2T dropped)",
             ((NOISE, "sqrt(-expm1(-2.0 * period / correlation_time))",
               "sqrt(-expm1(-period / correlation_time))"),),
             NOISE_SHIM, False),
    Mutation("gauss-markov-counter",
             "Gauss-Markov: update n draws pair n, the one of the initial value for n = 0",
             ((NOISE, "noise_normal_pair(seed, stream, n + 1, z);\n    return g->decay",
               "noise_normal_pair(seed, stream, n, z);\n    return g->decay"),),
             NOISE_SHIM, False),
    Mutation("random-drift-m2-index",
             "NGDrift's random drift: the m2j take the perturbations of the m1j",
             ((NGDRIFT_NOISE, "n->delta[DRIFT_HARMONICS + j];", "n->delta[j];"),),
             NOISE_FMU, False),
    Mutation("reading-one-period-late",
             "NGDrift's readings: reading n taken at (n + 1) T_p",
             ((NGDRIFT_NOISE, "const double e = (double)index * s->noise.pickoff_period;",
               "const double e = (double)(index + 1) * s->noise.pickoff_period;"),),
             NOISE_FMU, False),
    Mutation("random-drift-update-counter",
             "NGDrift's random drift: update n draws the normal of update n + 1",
             ((NGDRIFT_NOISE, "NOISE_STREAM_COEFFICIENT(i), n->update);",
               "NOISE_STREAM_COEFFICIENT(i), n->update + 1);"),),
             NOISE_FMU, False),
    # ---- the harmonic construction (first and second approximation with harmonics)
    Mutation("harmonic-m2-from-m1",
             "harmonics (C): the higher m2j take the m1j (index slip)",
             ((HARMONIC_FIRST, "m2[j + 2] = p->m2h[j];", "m2[j + 2] = p->m1h[j];"),),
             HARMONIC_SHIM, False),
    Mutation("harmonic-periodic-sine-sign",
             "harmonics, improved (C): sin((k+1) theta) by the angle sum with a sign lost",
             ((HARMONIC_FIRST, "sth1 = sth * ct + cth * st", "sth1 = sth * ct - cth * st"),),
             HARMONIC_SHIM, False),
    Mutation("harmonic-second-tau-harmonic",
             "harmonics, second (C): the power of exp(i tau) of w^a wb^b is r + a - b",
             ((HARMONIC_SECOND, "(i == 0 ? 1 : (i == 1 ? -1 : 0)) - a + b;",
               "(i == 0 ? 1 : (i == 1 ? -1 : 0)) + a - b;"),),
             HARMONIC_SHIM, False),
    Mutation("harmonic-second-binomial-sign",
             "harmonics, second (C): (1 - z^2)^j expanded with all signs +",
             ((HARMONIC_SECOND, "binom *= -(double)(j - k) / (k + 1);",
               "binom *= (double)(j - k) / (k + 1);"),),
             HARMONIC_SHIM, False),
    Mutation("harmonic-second-uz-conjugate",
             "harmonics, second (C): U_z = 2 Re(P_a w^a) with Re(P w) = Pr wr + Pi wi",
             ((HARMONIC_SECOND, "(sr * er - si * ei);", "(sr * er + si * ei);"),),
             HARMONIC_SHIM, False),
    Mutation("harmonic-second-w-division",
             "harmonics, second (C): W = Q/(1 - mu^2) by r_(k-2) = r_k + q_k",
             ((HARMONIC_SECOND, "r[k - 2] = r[k] - q_z[k];", "r[k - 2] = r[k] + q_z[k];"),),
             HARMONIC_SHIM, False),
)


class MutationError(Exception):
    """A mutation that no longer applies to the sources."""


def apply(mutation: Mutation, root: Path) -> dict[Path, str]:
    """Apply ``mutation`` in ``root``; returns the original text of each file changed."""
    originals: dict[Path, str] = {}
    for path, old, new in mutation.edits:
        file = root / path
        text = originals.get(file, file.read_text())
        originals.setdefault(file, text)
        current = file.read_text()
        if current.count(old) != 1:
            restore(originals)
            raise MutationError(f"{mutation.name}: {old!r} occurs {current.count(old)} "
                                f"times in {path}, not once")
        file.write_text(current.replace(old, new))
    return originals


def restore(originals: dict[Path, str]) -> None:
    """Undo :func:`apply`."""
    for file, text in originals.items():
        file.write_text(text)


@dataclass
class Outcome:
    """What noticed one mutation."""

    name: str
    failed: dict[str, int]
    """test file -> number of failed tests"""
    refused: bool | None
    """None: make_references not run"""
    seconds: float

    @property
    def killed(self) -> bool:
        return bool(self.failed) or bool(self.refused)


def selection(mutation: Mutation) -> tuple[str, ...]:
    """The pytest selection of ``mutation``."""
    return mutation.tests or TESTS


def models_of(tests: tuple[str, ...]) -> tuple[str, ...] | None:
    """The FMUs the tests need, sorted; None: all of them."""
    needed: set[str] = set()
    for test in tests:
        if test not in FMUS_NEEDED:
            return None
        needed.update(FMUS_NEEDED[test])
    return tuple(sorted(needed))


def _env(root: Path, models: tuple[str, ...] | None = None) -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(root)
    env["NGFMU_TEST_CROSS"] = "0"  # the selection runs the Linux binaries only
    env.pop("PYTEST_ADDOPTS", None)
    env.pop("NGFMU_TEST_MODELS", None)
    if models is not None:
        # none needed: a placeholder that no test asks the session fixture for
        env["NGFMU_TEST_MODELS"] = ",".join(models) or "NGDrift"
    return env


def run_tests(root: Path, tests: tuple[str, ...]) -> tuple[dict[str, int], str]:
    """Failed tests per file of a pytest run of ``tests`` in ``root``, and its output."""
    command = [sys.executable, "-m", "pytest", "-q", "-rfE", "--tb=no", "-p",
               "no:cacheprovider", *tests]
    run = subprocess.run(command, cwd=root, env=_env(root, models_of(tests)),
                         capture_output=True, text=True, check=False)
    failed: dict[str, int] = {}
    for line in run.stdout.splitlines():
        match = re.match(r"(FAILED|ERROR) (tests/[^:\s]+)", line)
        if match:
            failed[match.group(2)] = failed.get(match.group(2), 0) + 1
    if run.returncode not in (0, 1) and not failed:
        failed[f"(pytest exit status {run.returncode})"] = 1
    return failed, run.stdout + run.stderr


def make_references_refuses(root: Path) -> bool:
    """Build the FMUs of ``root`` and run make_references into a scratch folder."""
    dist = root / "dist"
    out = Path(tempfile.mkdtemp(prefix="mutate-refs-"))
    try:
        build = subprocess.run([sys.executable, "build_fmu.py", "--linux-only", "--dist",
                                str(dist), "--model", "NGDrift", "--model", "NGCompensator"],
                               cwd=root, env=_env(root), capture_output=True, text=True,
                               check=False)
        if build.returncode != 0:
            return True  # a mutation that does not build is noticed
        run = subprocess.run([sys.executable, "tools/make_references.py", "--fmu-dir",
                              str(dist), "--out", str(out)], cwd=root, env=_env(root),
                             capture_output=True, text=True, check=False)
        return run.returncode != 0
    finally:
        shutil.rmtree(out, ignore_errors=True)


def build_error(root: Path, mutation: Mutation) -> str:
    """The compiler's complaint about the mutated core sources (the FMU's warning flags,
    -Werror), or "" when they compile: a mutation that does not build tests nothing (an
    unused variable left behind is enough)."""
    sys.path.insert(0, str(ROOT))
    from ngfmu.fmu.compiler import WARNINGS, compiler

    core = root / "fmu_src" / "core"
    files = {path for path, _, _ in mutation.edits}
    if not all(f.startswith("fmu_src/core/") for f in files):
        return ""  # the model sources need the build's generated headers: the tests build them
    sources = sorted(core.glob("*.c")) if any(f.endswith(".h") for f in files) else [
        root / f for f in sorted(files)]
    for source in sources:
        run = subprocess.run([compiler(), "-std=c99", "-O2", *WARNINGS, "-I", str(core), "-c",
                              str(source), "-o", os.devnull], capture_output=True, text=True,
                             check=False)
        if run.returncode != 0:
            return run.stderr.strip().splitlines()[0] if run.stderr.strip() else "error"
    return ""


def check_copy(root: Path) -> None:
    """Refuse to run unless ``ngfmu`` imports from the copy (PYTHONPATH before site)."""
    probe = subprocess.run([sys.executable, "-c",
                            "import ngfmu.fmu.build as b; print(b.REPO_ROOT)"],
                           cwd=root, env=_env(root), capture_output=True, text=True, check=True)
    if Path(probe.stdout.strip()).resolve() != root.resolve():
        raise SystemExit(f"ngfmu resolves to {probe.stdout.strip()}, not the copy {root}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*", help="mutations to run (default: all)")
    parser.add_argument("--list", action="store_true", help="list the mutations and exit")
    parser.add_argument("--tests", nargs="+",
                        help="pytest selection for every mutation (default: each "
                             "mutation's own, TESTS for those without one)")
    parser.add_argument("--no-baseline", action="store_true",
                        help="skip the unmutated run that must pass")
    args = parser.parse_args(argv)
    by_name = {m.name: m for m in MUTATIONS}
    if args.list:
        for m in MUTATIONS:
            print(f"{m.name:34s} {m.description}")
        return 0
    unknown = [n for n in args.names if n not in by_name]
    if unknown:
        print(f"error: unknown mutation(s) {unknown}; see --list", file=sys.stderr)
        return 2
    selected = [by_name[n] for n in args.names] if args.names else list(MUTATIONS)

    def tests_of(mutation: Mutation) -> tuple[str, ...]:
        return tuple(args.tests) if args.tests else selection(mutation)

    root = Path(tempfile.mkdtemp(prefix="ngfmu-mutate-")) / "repo"
    shutil.copytree(ROOT, root, ignore=IGNORED)
    try:
        check_copy(root)
        for mutation in selected:  # before any work: every mutation applies and builds
            try:
                originals = apply(mutation, root)
            except MutationError as error:
                print(f"error: {error}", file=sys.stderr)
                return 2
            try:
                complaint = build_error(root, mutation)
            finally:
                restore(originals)
            if complaint:
                print(f"error: {mutation.name} does not build: {complaint}", file=sys.stderr)
                return 2
        if not args.no_baseline:
            # the unmutated copy passes each selection (one run per set of FMUs built)
            groups: dict[tuple[str, ...] | None, list[str]] = {}
            for mutation in selected:
                tests = tests_of(mutation)
                group = groups.setdefault(models_of(tests), [])
                group += [t for t in tests if t not in group]
            for tests in groups.values():
                failed, output = run_tests(root, tuple(tests))
                if failed:
                    print(output[-3000:], file=sys.stderr)
                    print("error: the unmutated copy does not pass; nothing to compare",
                          file=sys.stderr)
                    return 2
            if any(m.references for m in selected) and make_references_refuses(root):
                print("error: make_references refuses the unmutated copy", file=sys.stderr)
                return 2
        outcomes = []
        for mutation in selected:
            start = time.perf_counter()
            originals = apply(mutation, root)
            try:
                failed, _ = run_tests(root, tests_of(mutation))
                refused = make_references_refuses(root) if mutation.references else None
            finally:
                restore(originals)
            outcome = Outcome(mutation.name, failed, refused, time.perf_counter() - start)
            outcomes.append(outcome)
            print(_row(outcome), flush=True)
    finally:
        shutil.rmtree(root.parent, ignore_errors=True)
    print()
    print(format_table(outcomes, by_name))
    return 0 if all(o.killed or by_name[o.name].survives for o in outcomes) else 1


def _row(o: Outcome) -> str:
    failed = ", ".join(f"{Path(f).name.removeprefix('test_').removesuffix('.py')} {n}"
                       for f, n in sorted(o.failed.items())) or "-"
    references = {True: "refused", False: "accepted", None: "-"}[o.refused]
    return (f"{o.name:34s} {'killed' if o.killed else 'SURVIVED':8s} "
            f"{references:8s} {o.seconds:5.0f}s  {failed}")


def format_table(outcomes: list[Outcome], by_name: dict[str, Mutation]) -> str:
    """The closing table: mutation, verdict, make_references, failed tests per file."""
    lines = [f"{'mutation':34s} {'verdict':8s} {'make_ref':8s} {'time':>6s}  "
             "failed tests (file: count)"]
    lines += [_row(o) for o in outcomes]
    survivors = [o.name for o in outcomes if not o.killed]
    lines.append(f"{len(outcomes) - len(survivors)} of {len(outcomes)} killed"
                 + (f"; survived: {', '.join(survivors)}" if survivors else ""))
    for name in survivors:
        argued = by_name[name].survives
        lines.append(f"  {name}: {by_name[name].description}"
                     + (f" (expected: {argued})" if argued else ""))
    for o in outcomes:
        if o.killed and by_name[o.name].survives:
            lines.append(f"  {o.name} was expected to survive and was killed: revise its "
                         "argument")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
