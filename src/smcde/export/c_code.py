"""The controller of a scenario as C99 source for the user's microcontroller.

:func:`export_c` writes ``smcde_controller.h`` and ``smcde_controller.c``: the
sampled controller that ``smcde.simulate`` runs
(:func:`smcde.control.controller.controller_sample`: the law, then the state update),
the same floating-point operations in the same order, branching on the same named
codes (:mod:`smcde.scenario.codes`), with the resolved numbers of the scenario (b_hat included, as
estimated) baked in as exact double literals and f-hat and y_d^(0..n) printed by
SymPy's C code printer in the order of the stack program that computes them in the
simulation (:mod:`smcde.export.c_printer`). C99, ``<math.h>`` only, no
dynamic allocation, no variables outside functions except ``static const``
tables: all state lives in a ``smcde_state`` struct the caller owns. A replay of
a logged run and a closed loop with the simulation's plant integration reproduce
the simulation (tests/export/test_c_code.py).

With ``reference.source = "command"`` the reference is not baked in: the step takes the
command, ``smcde_step(s, t, meas, command)`` with ``command[SMCDE_COMMANDS]``, and runs
the controller's reference filter on it (:mod:`smcde.control.reference_filter`; its
state is in the struct). A scenario with ``source = "expression"`` keeps the signature
``smcde_step(s, t, meas)`` and ``smcde_reference``, so existing callers compile as they are.

A caller that already has y_d and its derivatives calls ``smcde_step_reference(s, t,
meas, reference)`` instead, ``reference[SMCDE_REFERENCE_SIZE]`` = y_d, y_d', ..., y_d^(n)
at t (either source; the filter neither runs nor moves): the step of
``DiscreteController.step(t, x, reference=...)``, an entry NaN or inf a fault (the last
good reference used, every entry, zeros before any; ``smcde_reference_faults`` counts
them).
"""

from __future__ import annotations

import os
import re
from importlib import metadata
from pathlib import Path

import sympy as sp

from ..engine.inputs import loop_inputs
from ..errors import ArgumentError
from ..estimation.pipeline import resolve
from ..files import atomic_write_text, output_set
from ..model.channels import ChannelsProblem
from ..model.controller_inputs import controller_config
from ..model.problem import Problem
from ..runtime.arguments import SCENARIO_OR_PROBLEM, instance, path
from ..scenario.channels import ChannelsScenario
from ..scenario.codes import Observer
from ..scenario.expressions import T, state_symbols
from ..scenario.spec import Scenario
from .c_channels import channels_c_source
from .c_observer import observer_length, observer_source, observer_struct_fields
from .c_printer import (
    HELPERS,
    StackOrderPrinter,
    check_printable,
    literal,
    parameter_names,
)
from .c_template import comment, constants, filter_source, finite_check, step_body

__all__ = ["export_c", "c_source", "HEADER_NAME", "SOURCE_NAME"]

HEADER_NAME = "smcde_controller.h"
SOURCE_NAME = "smcde_controller.c"

_PREFIX = re.compile(r"[a-z][a-z0-9_]*\Z")


def _version() -> str:
    try:
        return metadata.version("smcde")
    except metadata.PackageNotFoundError:  # run from a source tree
        return "(source tree)"


def _expressions(problem: Problem, p: str) -> tuple[str, list[str], list[str], set[str]]:
    """f-hat's C expression, the parameter constants it needs, y_d^(i) lines, helpers."""
    n = problem.order
    states = state_symbols(n)
    plant = problem.plant
    params = {name: sp.Symbol(name, real=True) for name in plant.parameters}
    names = {s: f"x[{i}]" for i, s in enumerate(states)} | {T: "t"}
    c_names = parameter_names(plant.parameters, p)
    names |= {params[name]: c for name, c in zip(plant.parameters, c_names)}
    check_printable(plant.f, "plant.f", set(names), "f-hat, the controller's model of f")
    f_printer = StackOrderPrinter(names, p)
    f_text = f_printer.doprint(plant.f)
    used = plant.f.free_symbols
    constants = [f"static const double {c} = {literal(problem.controller.params[name])}; "
                 f"/* f-hat parameter {comment(name)} "
                 f"({comment(problem.controller.sources.get(name, ''))}) */"
                 for name, c in zip(plant.parameters, c_names) if params[name] in used]
    # y_d^(i) as the simulation's table computes it: the same stack program as f
    # (smcde.model.reference), hence the same printer
    y_printer = StackOrderPrinter({T: "t"}, p)
    lines = []
    for i, expr in enumerate(problem.reference.derivatives):
        check_printable(expr, "reference.y_d", {T}, f"its derivative {i}")
        lines.append(f"    yd[{i}] = {y_printer.doprint(expr)};")
    return f_text, constants, lines, f_printer.used_helpers | y_printer.used_helpers


def _header(problem: Problem, p: str) -> str:
    P = p.upper()
    sc, ctrl = problem.scenario, problem.controller
    cs = sc.controller
    ts = literal(problem.sample_time)
    kind = problem.observer.code
    measured = sc.sensor.measured
    m = len(measured)
    measured_text = ("x_1..x_n" if measured == tuple(range(1, problem.order + 1)) else
                     ", ".join(f"x_{i}" for i in measured))
    observer_fields = observer_struct_fields(kind, problem.order, m, P,
                                             problem.observer.disturbance_order)
    limit = literal(float(sc.simulation.state_limit))
    step_arg = f"x[{P}_ORDER]" if kind == Observer.NONE else f"meas[{P}_MEASURED]"
    reading_arg = step_arg
    filt = controller_config(problem).ref_filter
    evaluated = "y_d^(0..n) and f-hat are" if filt is None else "f-hat is"
    if filt is None:
        command_text = command_defines = command_fields = command_proto = ""
        reference_proto = (f"void   {p}_reference(double t, double yd[{P}_ORDER + 1]); "
                           "/* y_d^(0..n)(t) */\n")
    else:
        ref = sc.reference
        limits = [f"reference.{name}" if getattr(ref, name) is not None else
                  "-+simulation.state_limit" for name in ("command_min", "command_max")]
        step_arg += f", const double command[{P}_COMMANDS]"
        command_text = (
            f" * The reference is given at run time: pass the command r at t in command[0]\n"
            f" * (reference.source = \"command\"); the reference filter (order n + 1, every\n"
            f" * pole at -{literal(ref.filter_bandwidth)} rad/s"
            + (f", rate limit {literal(ref.rate_limit)}" if ref.rate_limit else "")
            + (f", acceleration limit {literal(ref.accel_limit)}" if ref.accel_limit else "")
            + ")\n * turns it into y_d^(0..n), starting at rest at the first command. A command\n"
            f" * that is NaN, inf or outside [{P}_COMMAND_MIN, {P}_COMMAND_MAX] is a fault: the\n"
            " * last good command is held.\n")
        command_defines = (
            f"#define {P}_COMMANDS 1  /* the values of command[] {p}_step reads: r */\n"
            f"#define {P}_COMMAND_MIN {literal(filt.low)}  /* {limits[0]} */\n"
            f"#define {P}_COMMAND_MAX {literal(filt.high)}  /* {limits[1]} */\n")
        command_fields = (
            f"    double ref[{P}_ORDER + 1]; /* the reference filter: y_d^(0..n) of the next "
            "step */\n"
            "    double ref_good;    /* the last good command (held on a fault) */\n"
            "    double ref_faults;  /* commands that were faults */\n"
            "    double ref_started; /* 1 once the first step has run */\n"
            "    double ref_p, ref_q; /* the limiter's command and its rate */\n")
        command_proto = (f"long   {p}_command_faults(const {p}_state *s); "
                         "/* commands that were faults */\n"
                         f"double {p}_next_reference(const {p}_state *s, int i); "
                         "/* y_d^(i) of the next step */\n")
        reference_proto = ""
    moves = "" if filt is None else \
        " * The reference filter neither runs nor moves in such a sample.\n"
    x_hat_proto = "" if kind == Observer.NONE else (
        f"double {p}_x_hat(const {p}_state *s, int i); /* x_hat_(i+1) the law used last */\n")
    estimated = bool(controller_config(problem).estimate)
    estimate_fields = "" if not estimated else (
        "    double est_d;       /* the disturbance estimate d_k (controller."
        "disturbance_estimate) */\n"
        "    double est_s;       /* s^_(k+1), the model's prediction of the next s */\n"
        "    double est_primed;  /* 1 once est_s holds a prediction */\n")
    estimate_proto = "" if not estimated else (
        f"double {p}_disturbance_estimate(const {p}_state *s); /* d_k of the last step */\n")
    given_fields = (f"    double given[{P}_REFERENCE_SIZE]; /* the last good y_d^(0..n) given "
                    "(NaN before) */")
    return f"""\
/* {HEADER_NAME}: the sampled sliding-mode controller of scenario "{comment(sc.name)}".
 * Generated by smcde {_version()}; regenerate with `smcde export c SCENARIO --out DIR`.
 * {comment(sc.description)}
 * law = {cs.law}, compensation = {cs.compensation}, switching = {cs.switching},
 * b_hat = {literal(ctrl.b_hat)} ({comment(ctrl.sources.get("b_hat", ""))}).
 *
 * Call {p}_init once, then {p}_step once per sample, in order: at sample
 * k = 0, 1, 2, ... pass t = k * {P}_SAMPLE_TIME, computed as
 * (double)k * {P}_SAMPLE_TIME (s->k is k before the call), and the measured
 * {measured_text} at that instant (x_1 = y, x_(i+1) = the i-th derivative of y),
 * {P}_MEASURED values in that order; observer: {kind.key}.
{command_text} * {evaluated} evaluated at t. A caller that has y_d, y_d', ..., y_d^(n) at t
 * calls {p}_step_reference instead of {p}_step for that sample: they are used as
 * they are. A reference with an entry NaN or inf is a fault (the last good one
 * is used, zeros before any), counted by {p}_reference_faults(s).
{moves} * Hold the returned u (always finite and
 * within [u_min, u_max]) until the next sample. A reading that is NaN, inf or
 * beyond +-{P}_READING_LIMIT (simulation.state_limit) is a fault: the step uses that
 * channel's last good reading (y_d's value before any); a sample whose result would
 * be NaN or inf keeps the state it had and returns the last u. {p}_faults(s) counts
 * the samples with a fault. smcde's simulation samples at exactly
 * these t, so with them the C controller computes the simulation's numbers.
 *
 * Bit-for-bit agreement with smcde needs IEEE doubles, no -ffast-math and no
 * contraction of a*b + c into fused multiply-adds (GCC's default in -std=c99;
 * pass -ffp-contract=off otherwise); any other compiler setting differs in
 * the last bits only.
 */
#ifndef {P}_CONTROLLER_H
#define {P}_CONTROLLER_H

#define {P}_ORDER {problem.order}            /* n */
#define {P}_MEASURED {m}         /* m: the values {p}_step reads ({measured_text}) */
#define {P}_SAMPLE_TIME {ts}  /* Ts, seconds */
#define {P}_U_MIN {literal(problem.plant.u_min)}  /* the returned u is within [U_MIN, U_MAX] */
#define {P}_U_MAX {literal(problem.plant.u_max)}
#define {P}_READING_LIMIT {limit}  /* |reading| beyond it (or NaN, inf) is a fault */
#define {P}_REFERENCE_SIZE ({P}_ORDER + 1)  /* y_d^(0..n): what {p}_step_reference reads */
{command_defines}
/* The controller's state: plain doubles, owned by the caller. */
struct {p}_state {{
    double lambda[{P}_ORDER]; /* Eq. 11 state lambda_1..lambda_n (0 without it) */
    double w;      /* super-twisting integral (0 unless law = super-twisting) */
    double xi;     /* chen-ge-ren auxiliary state (0 unless that compensation) */
    double k;      /* samples taken: the next step is at t = k * {P}_SAMPLE_TIME */
    double last_u, last_v, last_s, last_e, last_delta_u; /* of the last step (NaN before) */
    double good[{P}_MEASURED]; /* each channel's last good reading (NaN before) */
    double good_u;  /* the last u returned (NaN before) */
    double faults;  /* samples with a fault */
{observer_fields}{estimate_fields}{command_fields}{given_fields}
    double given_faults; /* references given with an entry NaN or inf */
}};
typedef struct {p}_state {p}_state;

void   {p}_init({p}_state *s);                                  /* lambda = 0, integral = 0 */
double {p}_step({p}_state *s, double t, const double {step_arg}); /* returns u */
double {p}_step_reference({p}_state *s, double t, const double {reading_arg},
{" " * (len(p) + 23)}const double reference[{P}_REFERENCE_SIZE]); /* y_d^(0..n) given */
long   {p}_faults(const {p}_state *s);        /* samples with a fault so far */
long   {p}_reference_faults(const {p}_state *s); /* references given with NaN or inf */
{command_proto}
double {p}_last_v(const {p}_state *s);        /* designed control v (before saturation) */
double {p}_last_s(const {p}_state *s);        /* sliding variable s (Eq. 2) */
double {p}_last_u(const {p}_state *s);        /* u = sat(v) */
double {p}_last_e(const {p}_state *s);        /* compensated error y - y_d - lambda_1 */
double {p}_last_delta_u(const {p}_state *s);  /* u - v */
double {p}_lambda(const {p}_state *s, int i); /* lambda_(i+1), for the next step */
double {p}_w(const {p}_state *s);             /* super-twisting integral, for the next step */
double {p}_xi(const {p}_state *s);            /* chen-ge-ren state, for the next step */
{x_hat_proto}{estimate_proto}
{reference_proto}\
double {p}_f_hat(const double x[{P}_ORDER], double t);     /* the controller's f(x, t) */

#endif /* {P}_CONTROLLER_H */
"""


def c_source(problem: Problem | Scenario | ChannelsProblem | ChannelsScenario, *,
             prefix: str = "smcde") -> tuple[str, str]:
    """The text of ``smcde_controller.h`` and ``smcde_controller.c`` for a problem.

    Parameters
    ----------
    problem : Problem or Scenario
        A scenario is resolved first (:func:`smcde.resolve`:
        b_hat estimated when it says "estimate"). A multi-input scenario or its
        ``ChannelsProblem`` gets the multi-input controller
        (:func:`smcde.export.c_channels.channels_c_source`: ``u`` as an array).
    prefix : str
        The prefix of every external name (``smcde_step``, ``SMCDE_ORDER``, ...); a
        lower-case C identifier. Another prefix lets several controllers link into
        one program.

    Returns
    -------
    header, source : str

    Raises
    ------
    ScenarioError
        ``prefix`` is not a lower-case identifier, or f-hat or a derivative of y_d
        contains a node the C printer cannot generate (the message names the key).
    """
    channels = isinstance(problem, (ChannelsScenario, ChannelsProblem))
    if not channels:
        instance("problem", problem, Scenario, Problem, what=SCENARIO_OR_PROBLEM)
    if not isinstance(prefix, str) or not _PREFIX.match(prefix):
        raise ArgumentError("prefix", prefix, "a lower-case C identifier such as 'smcde' "
                                              "or 'motor'")
    if channels:
        return channels_c_source(problem, prefix=prefix, header_name=HEADER_NAME,
                                 version=_version())
    problem = resolve(problem) if isinstance(problem, Scenario) else problem
    sh, va = loop_inputs(problem)
    p, P = prefix, prefix.upper()
    f_text, params, yd_lines, helpers = _expressions(problem, p)
    observer_text, observer_helpers = observer_source(problem, p)
    helpers = helpers | observer_helpers
    helper_text = "".join("\n" + HELPERS[name].format(p=p) for name in sorted(helpers))
    yd_body = "\n".join(yd_lines)
    name = comment(problem.scenario.name)
    kind = problem.observer.code
    m = len(problem.scenario.sensor.measured)
    measured_state = ", ".join(str(i - 1) for i in problem.scenario.sensor.measured)
    obs_length = observer_length(kind, problem.order, m, problem.observer.disturbance_order)
    # the observer starts where the compiled controller's does: every state 0 (its first
    # sample is the one with count == 0)
    observer_init = "" if kind == Observer.NONE else (
        f"    s->u_prev = 0.0;\n    s->count = 0.0;\n"
        f"    for (i = 0; i < {obs_length}; i++)\n        s->obs[i] = 0.0;\n"
        f"    for (i = 0; i < {P}_ORDER; i++)\n        s->x_hat[i] = 0.0;\n")
    x_hat_def = "" if problem.observer.code == Observer.NONE else (
        f"double {p}_x_hat(const {p}_state *s, int i) {{ return s->x_hat[i]; }}\n")
    estimated = bool(controller_config(problem).estimate)
    estimate_init = "    s->est_d = s->est_s = s->est_primed = 0.0;\n" if estimated else ""
    if estimated:
        x_hat_def += (f"double {p}_disturbance_estimate(const {p}_state *s) "
                      "{ return s->est_d; }\n")
    cfg = controller_config(problem)
    filtered = cfg.ref_filter is not None
    filter_text = filter_source(cfg, p) + "\n" if filtered else ""
    if filtered:  # the filter's state starts at 0; its first step starts it at the command
        reference_def = ""
        filter_init = (f"    for (i = 0; i <= {P}_ORDER; i++)\n        s->ref[i] = 0.0;\n"
                       "    s->ref_good = s->ref_faults = s->ref_started = 0.0;\n"
                       "    s->ref_p = s->ref_q = 0.0;\n")
        x_hat_def += (f"long {p}_command_faults(const {p}_state *s) "
                      "{ return (long)s->ref_faults; }\n"
                      f"double {p}_next_reference(const {p}_state *s, int i) "
                      "{ return s->ref[i]; }\n")
    else:
        filter_init = ""
        reference_def = (f"\nvoid {p}_reference(double t, double yd[{P}_ORDER + 1])\n{{\n"
                         f"    (void)t;\n{yd_body}\n}}\n")
    source = f"""\
/* {SOURCE_NAME}: generated by smcde {_version()} from scenario "{name}";
 * see {HEADER_NAME}. The operations are those of smcde's compiled loop, in its order. */
#include <math.h>
#include "{HEADER_NAME}"

#if defined(__clang__)
#pragma STDC FP_CONTRACT OFF
#endif

/* The resolved numbers, as exact double literals. */
{chr(10).join(constants(problem, controller_config(problem), va, p) + params)}
static const int {p}_measured_state[{P}_MEASURED] = {{{measured_state}}}; /* 0-based */
{helper_text}
double {p}_f_hat(const double x[{P}_ORDER], double t)
{{
    (void)x;
    (void)t;
    return {f_text};
}}
{observer_text}{reference_def}
void {p}_init({p}_state *s)
{{
    int i;
    for (i = 0; i < {P}_ORDER; i++)
        s->lambda[i] = 0.0;
    s->w = 0.0;
    s->xi = 0.0;
    s->k = 0.0;
    s->last_u = s->last_v = s->last_s = s->last_e = s->last_delta_u = NAN;
    for (i = 0; i < {P}_MEASURED; i++)
        s->good[i] = NAN;
    s->good_u = NAN;
    s->faults = 0.0;
    for (i = 0; i < {P}_REFERENCE_SIZE; i++)
        s->given[i] = NAN;
    s->given_faults = 0.0;
{observer_init}{estimate_init}{filter_init}}}

{finite_check(None if kind == Observer.NONE else obs_length, p, estimated, filtered)}
{filter_text}{step_body(cfg, p)}
{step_body(cfg, p, given=True)}
double {p}_last_v(const {p}_state *s) {{ return s->last_v; }}
double {p}_last_s(const {p}_state *s) {{ return s->last_s; }}
double {p}_last_u(const {p}_state *s) {{ return s->last_u; }}
double {p}_last_e(const {p}_state *s) {{ return s->last_e; }}
double {p}_last_delta_u(const {p}_state *s) {{ return s->last_delta_u; }}
double {p}_lambda(const {p}_state *s, int i) {{ return s->lambda[i]; }}
double {p}_w(const {p}_state *s) {{ return s->w; }}
double {p}_xi(const {p}_state *s) {{ return s->xi; }}
long {p}_faults(const {p}_state *s) {{ return (long)s->faults; }}
long {p}_reference_faults(const {p}_state *s) {{ return (long)s->given_faults; }}
{x_hat_def}"""
    return _header(problem, p), source


def export_c(problem: Problem | Scenario | ChannelsProblem | ChannelsScenario,
             out_dir: str | os.PathLike, *,
             prefix: str = "smcde") -> list[Path]:
    """Write ``smcde_controller.h`` and ``smcde_controller.c`` into ``out_dir``.

    The two files are written as one set (:func:`smcde.files.output_set`): both or,
    if interrupted, neither. See :func:`c_source` for the parameters.

    Returns
    -------
    list of Path
        The header and the source.

    Examples
    --------
    >>> import smcde, tempfile
    >>> sc = smcde.load_scenario("liu-motor")
    >>> [p.name for p in export_c(sc, tempfile.mkdtemp())]
    ['smcde_controller.h', 'smcde_controller.c']
    """
    out_dir = path("out_dir", out_dir)
    header, source = c_source(problem, prefix=prefix)
    with output_set(out_dir, record=False) as out:  # no bookkeeping among the C files
        return [atomic_write_text(Path(out) / HEADER_NAME, header),
                atomic_write_text(Path(out) / SOURCE_NAME, source)]
