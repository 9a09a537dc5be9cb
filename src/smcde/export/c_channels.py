"""The controller of a multi-input scenario as C99 source (m > 1 inputs, u as an array).

:func:`channels_c_source` prints ``smcde_controller.h`` and ``smcde_controller.c`` for a
:class:`~smcde.model.channels.ChannelsProblem`: the operations of the multi-input
controller sample (:func:`smcde.control.channels.channels_sample`) in its order, with
the resolved numbers baked in as exact double literals. Per sample:

1. each reading checked (NaN, inf or beyond the state limit: that state's last good
   reading, y_d_i^(j) before any), as :class:`~smcde.export.stepping_channels.ChannelsController`;
2. the ``[plant.definitions]``, f_hat_i and B_hat(x_k) at ``[controller.params]``, printed
   by the single-input export's printer (:class:`~smcde.export.c_printer.StackOrderPrinter`)
   in the order of the stack programs the simulation runs;
3. per channel e_i, s_i (Eq. 2) and w_i, what Eq. 14 gives for (b_hat v) of that
   channel alone (the single-input law with b_hat = 1);
4. B_hat v = w by Gaussian elimination with partial pivoting, and rcond_1 of B_hat from
   the same factors (:func:`smcde.control.channels.lu_solve`, the same loops); below
   ``RCOND_MIN`` (or NaN) the sample is a fault;
5. u_j = sat_j(v_j) on [u_min_j, u_max_j], delta_u = u - v, and each lambda_i advanced by
   the exact zero-order hold of Eq. 11 driven by (B_hat delta_u)_i.

A sample that is a fault for B_hat, or whose v or lambda would not be finite, keeps the
lambda it had and returns the last u (sat(0) at the start); ``{p}_faults`` counts the
samples with a fault. Fed the states of ``smcde.simulate`` the C returns its u bit for
bit (tests/export/test_c_channels.py). C99, ``<math.h>`` only, no allocation, no
variables outside functions except ``static const`` tables.
"""

from __future__ import annotations

import sympy as sp

from ..control.channels import RCOND_MIN
from ..errors import ArgumentError, Finding, ScenarioError
from ..model.channels import ChannelsProblem, resolve_channels
from ..runtime.arguments import instance
from ..scenario.channels import ChannelsScenario
from ..scenario.codes import Compensation, Law, Switching
from ..scenario.expressions import T, state_symbols
from .c_printer import HELPERS, StackOrderPrinter, check_printable, literal, parameter_names
from .c_template import c_array, comment

__all__ = ["channels_c_source", "channels_problem", "refuse_unprinted", "PRINTED"]


def channels_problem(problem: ChannelsProblem | ChannelsScenario) -> ChannelsProblem:
    """The resolved problem of a multi-input scenario (a problem as it is)."""
    instance("problem", problem, ChannelsScenario, ChannelsProblem,
             what="a multi-input scenario or its ChannelsProblem")
    return resolve_channels(problem) if isinstance(problem, ChannelsScenario) else problem


def _model(problem: ChannelsProblem, p: str) -> tuple[str, list[str], set[str]]:
    """``{p}_model``'s body lines (the definitions into g, f_hat, B_hat), the parameter
    constants they use, and the helpers they call."""
    sc = problem.scenario
    parsed = sc.parsed
    m = sc.outputs
    defined = parsed["definitions"]
    names = {s: f"x[{i}]" for i, s in enumerate(state_symbols(sc.states))} | {T: "t"}
    names |= {sp.Symbol(name, real=True): f"g[{d}]" for d, (name, _) in enumerate(defined)}
    params = {name: sp.Symbol(name, real=True) for name in problem.parameters}
    c_names = parameter_names(problem.parameters, p)
    names |= {params[name]: c for name, c in zip(problem.parameters, c_names)}
    printer = StackOrderPrinter(names, p)
    allowed = set(names)
    lines, used = [], set()
    for d, (name, expr) in enumerate(defined):
        check_printable(expr, f"plant.definitions.{name}", allowed)
        lines.append(f"    g[{d}] = {printer.doprint(expr)}; /* {comment(name)} */")
        used |= expr.free_symbols
    for i, expr in enumerate(parsed["f_defined"]):
        check_printable(expr, f"plant.f[{i}]", allowed, "f_hat, the controller's model of f")
        lines.append(f"    f[{i}] = {printer.doprint(expr)};")
        used |= expr.free_symbols
    key = "controller.b_hat" if "b_hat" in sc.raw.get("controller", {}) else "plant.b"
    for i, row in enumerate(parsed["b_hat_defined"]):
        for j, expr in enumerate(row):
            check_printable(expr, f"{key}[{i}][{j}]", allowed, "B_hat, the controller's B")
            lines.append(f"    b[{i * m + j}] = {printer.doprint(expr)}; "
                         f"/* b_hat_{i + 1}{j + 1} */")
            used |= expr.free_symbols
    constants = [f"static const double {c} = {literal(value)}; /* {comment(name)}, of "
                 + ("[controller.params] */" if name in sc.controller_params else
                    "[plant.params] */")
                 for name, c, value in zip(problem.parameters, c_names, problem.p_hat)
                 if params[name] in used]
    return "\n".join(lines), constants, printer.used_helpers


def _reference(problem: ChannelsProblem, p: str) -> tuple[str, set[str]]:
    """``{p}_reference``'s body: y_d_i^(0..n_i), channel by channel, as the table's stack
    programs compute them."""
    printer = StackOrderPrinter({T: "t"}, p)
    lines, at = [], 0
    for i, derivatives in enumerate(problem.scenario.parsed["derivatives"]):
        for j, expr in enumerate(derivatives):
            check_printable(expr, f"reference.y_d[{i}]", {T}, f"its derivative {j}")
            lines.append(f"    yd[{at}] = {printer.doprint(expr)}; /* y_d_{i + 1}^({j}) */")
            at += 1
    return "\n".join(lines), printer.used_helpers


def _switching(switching: Switching, p: str) -> str:
    """reach = eta_i sw(sigma) as :func:`smcde.control.controller.switching` computes it."""
    if switching == Switching.SIGN:
        return f"reach = {p}_eta[i] * (sigma > 0 ? 1.0 : (sigma < 0 ? -1.0 : 0.0));"
    if switching == Switching.SAT:
        return (f"q = sigma / {p}_phi[i];\n"
                f"        reach = {p}_eta[i] * (q > 1.0 ? 1.0 : (q < -1.0 ? -1.0 : q));")
    return f"reach = {p}_eta[i] * tanh(sigma / {p}_phi[i]);"


def _header(problem: ChannelsProblem, p: str, header_name: str, version: str) -> str:
    P = p.upper()
    sc = problem.scenario
    m, nx = sc.outputs, sc.states
    given = "b_hat" in sc.raw.get("controller", {})
    limits = "".join(
        f"#define {P}_U_MIN_{j + 1} {literal(lo)}  /* u_{j + 1} is within "
        f"[U_MIN_{j + 1}, U_MAX_{j + 1}] */\n#define {P}_U_MAX_{j + 1} {literal(hi)}\n"
        for j, (lo, hi) in enumerate(zip(sc.u_min, sc.u_max)))
    orders = ", ".join(str(n) for n in sc.order)
    limit = literal(float(sc.simulation.state_limit))
    return f"""\
/* {header_name}: the sampled multi-input sliding-mode controller of scenario
 * "{comment(sc.name)}". Generated by smcde {version}; regenerate with
 * `smcde export c SCENARIO --out DIR`.
 * {comment(sc.description)}
 * m = {m} inputs and outputs, orders n_i = {orders} (N = {nx} states), law = {sc.law},
 * compensation = {sc.compensation}, switching = {sc.switching}; B_hat = {
        "controller.b_hat" if given else "plant.b"} and f_hat = plant.f at [controller.params].
 *
 * Call {p}_init once, then {p}_step once per sample, in order: at sample
 * k = 0, 1, 2, ... pass t = (double)k * {P}_SAMPLE_TIME (s->k is k before the call)
 * and the measured x_1..x_N at that instant, channel by channel (y_1, y_1', ..,
 * y_1^(n_1 - 1), y_2, ..), {P}_MEASURED values; the step writes u_1..u_m into
 * u[{P}_INPUTS] (each within [U_MIN_j, U_MAX_j], always finite) and returns 1 if the
 * sample was a fault, else 0. Hold u until the next sample. y_d_i^(0..n_i), f_hat and
 * B_hat(x) are evaluated at t. A reading that is NaN, inf or beyond +-{P}_READING_LIMIT
 * (simulation.state_limit) is a fault: the step uses that state's last good reading
 * (y_d_i^(j) for y_i^(j) before any). A sample whose B_hat(x_k) has rcond_1 below
 * {P}_RCOND_MIN (or NaN), or whose result would not be finite, keeps lambda and returns
 * the last u (sat(0) at the start). {p}_faults(s) counts the samples with a fault.
 *
 * Bit-for-bit agreement with smcde needs IEEE doubles, no -ffast-math and no
 * contraction of a*b + c into fused multiply-adds (GCC's default in -std=c99;
 * pass -ffp-contract=off otherwise); any other compiler setting differs in
 * the last bits only.
 */
#ifndef {P}_CONTROLLER_H
#define {P}_CONTROLLER_H

#define {P}_INPUTS {m}            /* m: the inputs u_1..u_m {p}_step writes */
#define {P}_OUTPUTS {m}           /* m: the outputs y_1..y_m */
#define {P}_ORDER {nx}             /* N = n_1 + .. + n_m: the states x_1..x_N */
#define {P}_MEASURED {nx}          /* the values {p}_step reads (x_1..x_N) */
#define {P}_REFERENCES {nx + m}       /* y_d_i^(0..n_i) of every channel, in order */
#define {P}_SAMPLE_TIME {literal(problem.sample_time)}  /* Ts, seconds */
{limits}#define {P}_READING_LIMIT {limit}  /* |reading| beyond it (or NaN, inf) is a fault */
#define {P}_RCOND_MIN {literal(RCOND_MIN)}  /* B_hat(x_k) with rcond_1 below it is a fault */

/* The controller's state: plain doubles, owned by the caller. */
struct {p}_state {{
    double lambda[{P}_ORDER]; /* Eq. 11: lambda_i1..lambda_in_i per channel, in the order of x */
    double k;                 /* samples taken: the next step is at t = k * {P}_SAMPLE_TIME */
    double last_u[{P}_INPUTS], last_v[{P}_INPUTS], last_delta_u[{P}_INPUTS]; /* NaN before */
    double last_s[{P}_OUTPUTS], last_e[{P}_OUTPUTS]; /* of the last step (NaN on a fault) */
    double rcond;             /* rcond_1 of B_hat(x_k) at the last step (NaN before) */
    double good[{P}_MEASURED]; /* each state's last good reading (NaN before) */
    double good_u[{P}_INPUTS]; /* the last u returned (sat(0) before) */
    double faults;            /* samples with a fault */
}};
typedef struct {p}_state {p}_state;

void   {p}_init({p}_state *s);       /* lambda = 0 */
int    {p}_step({p}_state *s, double t, const double x[{P}_MEASURED],
            double u[{P}_INPUTS]); /* writes u; 1 if the sample was a fault */
long   {p}_faults(const {p}_state *s);          /* samples with a fault so far */
double {p}_last_u(const {p}_state *s, int j);   /* u_(j+1) = sat(v_(j+1)) */
double {p}_last_v(const {p}_state *s, int j);   /* v_(j+1), before saturation */
double {p}_last_delta_u(const {p}_state *s, int j); /* u_(j+1) - v_(j+1) */
double {p}_last_s(const {p}_state *s, int i);   /* s_(i+1) (Eq. 2) */
double {p}_last_e(const {p}_state *s, int i);   /* y_(i+1) - y_d_(i+1) - lambda_(i+1),1 */
double {p}_rcond(const {p}_state *s);           /* rcond_1 of B_hat at the last step */
double {p}_lambda(const {p}_state *s, int q);   /* lambda at x's index q, for the next step */
void   {p}_reference(double t, double yd[{P}_REFERENCES]); /* y_d_i^(0..n_i)(t) */
void   {p}_f_hat(const double x[{P}_ORDER], double t, double f[{P}_OUTPUTS]); /* f_hat(x, t) */
void   {p}_b_hat(const double x[{P}_ORDER], double t,
              double b[{P}_INPUTS * {P}_INPUTS]); /* B_hat(x, t), row by row */

#endif /* {P}_CONTROLLER_H */
"""


def _int_array(values) -> str:
    return "{" + ", ".join(str(int(v)) for v in values) + "}"


#: the (law, compensation) pairs the C text prints for m > 1
PRINTED = ((Law.SMC, Compensation.PAPER), (Law.SMC, Compensation.NONE))


def refuse_unprinted(scenario: ChannelsScenario) -> None:
    """One-line :class:`ScenarioError` for a law or compensation the multi-input C text
    does not print (super-twisting, ``deadzone``, ``chen-ge-ren``): a C file that ran a
    different law than the simulation would pass for the controller that was verified."""
    if (scenario.law_code, scenario.compensation_code) not in PRINTED:
        key, value = ("controller.law", scenario.law) if scenario.law_code != Law.SMC else \
            ("controller.compensation", scenario.compensation)
        raise ScenarioError(Finding(key, (
            f"= {value!r}: the C export (and the FMU built from it) of a multi-input "
            'controller prints law = "smc" with compensation = "paper" or "none" only; '
            "simulate it or step it with smcde.DiscreteController")))


def channels_c_source(problem: ChannelsProblem | ChannelsScenario, *, prefix: str,
                      header_name: str, version: str) -> tuple[str, str]:
    """The text of the header and the source of a multi-input controller.

    Parameters
    ----------
    problem : ChannelsProblem or ChannelsScenario
        A scenario is resolved first.
    prefix : str
        The prefix of every external name (checked by the caller,
        :func:`smcde.export.c_code.c_source`).
    header_name, version : str
        The header's file name (the source includes it) and smcde's version.

    Returns
    -------
    header, source : str

    Raises
    ------
    ScenarioError
        A definition, f_hat_i, b_hat_ij or a derivative of y_d_i holds a node the C printer
        cannot generate (the message names the key).

    References
    ----------
    Eqs. 2, 11 and 14 per channel, B_hat(x_k) v = w; docs/many-inputs.md.

    Examples
    --------
    >>> from smcde.scenario.channels import channels_from_dict
    >>> header, source = channels_c_source(channels_from_dict({
    ...     "plant": {"outputs": 2, "order": [1, 2], "b": [["2", "0.5"], ["0", "1"]],
    ...               "u_max": [1.0, 1.0]}, "reference": {"y_d": ["1", "sin(t)"]},
    ...     "controller": {"eta": [0.5, 0.5]}, "simulation": {"t_final": 1.0}}),
    ...     prefix="smcde", header_name="smcde_controller.h", version="0")
    >>> [line for line in header.splitlines() if line.startswith("#define SMCDE_INPUTS")]
    ['#define SMCDE_INPUTS 2            /* m: the inputs u_1..u_m smcde_step writes */']
    """
    problem = channels_problem(problem)
    refuse_unprinted(problem.scenario)
    if not isinstance(prefix, str) or not prefix.isidentifier():
        raise ArgumentError("prefix", prefix, "a lower-case C identifier")
    p, P = prefix, prefix.upper()
    sc, row, cfg = problem.scenario, problem.row, problem.config
    n_max = max(sc.order)
    model_body, params, model_helpers = _model(problem, p)
    reference_body, reference_helpers = _reference(problem, p)
    helpers = model_helpers | reference_helpers
    helper_text = "".join("\n" + HELPERS[name].format(p=p) for name in sorted(helpers))
    definitions = cfg.definitions
    offsets = [int(v) for v in cfg.offsets]
    yd_offsets = [o + i for i, o in enumerate(offsets)]
    # the place of y_d_i^(j) in yd[] for the state y_i^(j): the held value before any reading
    reading_reference = [yd_offsets[i] + j for i, n in enumerate(sc.order) for j in range(n)]
    switching = Switching(cfg.switching)
    uses_phi = switching in (Switching.SAT, Switching.TANH)

    def table(name: str, shape: str, values, what: str) -> str:
        return f"static const double {p}_{name}{shape} = {c_array(values)}; /* {what} */"

    constants = [
        f"static const int {p}_order[{P}_OUTPUTS] = {_int_array(sc.order)}; /* n_i */",
        f"static const int {p}_offset[{P}_OUTPUTS] = {_int_array(offsets)}; "
        "/* index of y_i in x */",
        f"static const int {p}_yd_offset[{P}_OUTPUTS] = {_int_array(yd_offsets)}; "
        "/* index of y_d_i in yd[] */",
        f"static const int {p}_reading_reference[{P}_MEASURED] = "
        f"{_int_array(reading_reference)}; /* y_d_i^(j) in yd[] for the state y_i^(j) */",
        table("c", f"[{P}_OUTPUTS][{n_max}]", row.c, "controller.c per channel (c_in = 1), "
              "zero past n_i"),
        table("rows", f"[{P}_OUTPUTS][{n_max + 1}][{n_max}]", row.rows,
              "first rows of A_i^0..A_i^(n_i) (Eq. 13)"),
        table("phi_m", f"[{P}_OUTPUTS][{n_max}][{n_max}]", row.phi_m,
              "Phi_i = exp(A_i Ts) (Eq. 11)"),
        table("gamma", f"[{P}_OUTPUTS][{n_max}]", row.gamma, "Gamma_i, the ZOH input column"),
        table("eta", f"[{P}_OUTPUTS]", row.eta, "controller.eta, switching gains"),
        table("k", f"[{P}_OUTPUTS]", row.k, "controller.k, exponential reaching gains"),
        table("u_min", f"[{P}_INPUTS]", row.u_min, "plant.u_min"),
        table("u_max", f"[{P}_INPUTS]", row.u_max, "plant.u_max"),
    ]
    if uses_phi:
        constants.append(table("phi", f"[{P}_OUTPUTS]", row.phi, "controller.boundary_layer"))
    zero_u = [min(max(0.0, lo), hi) for lo, hi in zip(row.u_min, row.u_max)]
    constants.append(table("u_zero", f"[{P}_INPUTS]", zero_u,
                           "sat(0): the u held before any sample"))
    constants += params
    g_decl = f"double g[{definitions}];" if definitions else "double g[1];"
    g_void = "" if definitions else "    (void)g;\n"
    local_q = ", q" if switching == Switching.SAT else ""
    source = f"""\
/* smcde_controller.c: generated by smcde {version} from scenario "{comment(sc.name)}";
 * see {header_name}. The operations are those of smcde's compiled multi-input loop, in
 * its order. */
#include <math.h>
#include "{header_name}"

#if defined(__clang__)
#pragma STDC FP_CONTRACT OFF
#endif

/* The resolved numbers, as exact double literals. */
{chr(10).join(constants)}
{helper_text}
/* The [plant.definitions] into g, f_hat into f and B_hat (row by row) into b, at
 * [controller.params]: the simulation's stack programs, in their order. */
static void {p}_model(const double x[{P}_ORDER], double t, double g[], double f[{P}_OUTPUTS],
                      double b[{P}_INPUTS * {P}_INPUTS])
{{
    (void)x;
    (void)t;
{g_void}{model_body}
}}

void {p}_reference(double t, double yd[{P}_REFERENCES])
{{
    (void)t;
{reference_body}
}}

void {p}_f_hat(const double x[{P}_ORDER], double t, double f[{P}_OUTPUTS])
{{
    {g_decl}
    double b[{P}_INPUTS * {P}_INPUTS];
    {p}_model(x, t, g, f, b);
}}

void {p}_b_hat(const double x[{P}_ORDER], double t, double b[{P}_INPUTS * {P}_INPUTS])
{{
    {g_decl}
    double f[{P}_OUTPUTS];
    {p}_model(x, t, g, f, b);
}}

void {p}_init({p}_state *s)
{{
    int i;
    for (i = 0; i < {P}_ORDER; i++)
        s->lambda[i] = 0.0;
    s->k = 0.0;
    for (i = 0; i < {P}_INPUTS; i++) {{
        s->last_u[i] = s->last_v[i] = s->last_delta_u[i] = NAN;
        s->good_u[i] = {p}_u_zero[i];
    }}
    for (i = 0; i < {P}_OUTPUTS; i++)
        s->last_s[i] = s->last_e[i] = NAN;
    for (i = 0; i < {P}_MEASURED; i++)
        s->good[i] = NAN;
    s->rcond = NAN;
    s->faults = 0.0;
}}

/* out <- (LU)^-1 P rhs: forward (unit lower), then back substitution. */
static void {p}_substitute(double lu[{P}_INPUTS][{P}_INPUTS], const int perm[{P}_INPUTS],
                           const double rhs[{P}_INPUTS], double out[{P}_INPUTS])
{{
    int i, j;
    for (i = 0; i < {P}_INPUTS; i++) {{
        double total = rhs[perm[i]];
        for (j = 0; j < i; j++)
            total -= lu[i][j] * out[j];
        out[i] = total;
    }}
    for (i = {P}_INPUTS - 1; i >= 0; i--) {{
        double total = out[i];
        for (j = i + 1; j < {P}_INPUTS; j++)
            total -= lu[i][j] * out[j];
        out[i] = total / lu[i][i];
    }}
}}

/* out <- the solution of a out = rhs (Gaussian elimination with partial pivoting);
 * returns rcond_1 = 1 / (||a||_1 ||a^-1||_1) from the same factors, 0 when singular. */
static double {p}_solve(double a[{P}_INPUTS][{P}_INPUTS], const double rhs[{P}_INPUTS],
                        double out[{P}_INPUTS])
{{
    double lu[{P}_INPUTS][{P}_INPUTS], column[2 * {P}_INPUTS], norm = 0.0, inverse = 0.0;
    int perm[{P}_INPUTS], i, j, k, c;
    for (j = 0; j < {P}_INPUTS; j++) {{
        double total = 0.0;
        for (i = 0; i < {P}_INPUTS; i++) {{
            lu[i][j] = a[i][j];
            total += fabs(a[i][j]);
        }}
        norm = (total > norm || total != total) ? total : norm;
    }}
    for (i = 0; i < {P}_INPUTS; i++)
        perm[i] = i;
    for (k = 0; k < {P}_INPUTS; k++) {{
        int pivot = k;
        for (i = k + 1; i < {P}_INPUTS; i++)
            if (fabs(lu[i][k]) > fabs(lu[pivot][k]))
                pivot = i;
        if (lu[pivot][k] == 0.0)
            return 0.0;
        if (pivot != k) {{
            int held = perm[k];
            for (j = 0; j < {P}_INPUTS; j++) {{
                double swap = lu[k][j];
                lu[k][j] = lu[pivot][j];
                lu[pivot][j] = swap;
            }}
            perm[k] = perm[pivot];
            perm[pivot] = held;
        }}
        for (i = k + 1; i < {P}_INPUTS; i++) {{
            lu[i][k] = lu[i][k] / lu[k][k];
            for (j = k + 1; j < {P}_INPUTS; j++)
                lu[i][j] -= lu[i][k] * lu[k][j];
        }}
    }}
    {p}_substitute(lu, perm, rhs, out);
    for (c = 0; c < {P}_INPUTS; c++) {{
        double total = 0.0;
        for (i = 0; i < {P}_INPUTS; i++)
            column[{P}_INPUTS + i] = i == c ? 1.0 : 0.0;
        {p}_substitute(lu, perm, column + {P}_INPUTS, column);
        for (i = 0; i < {P}_INPUTS; i++)
            total += fabs(column[i]);
        inverse = (total > inverse || total != total) ? total : inverse;
    }}
    return 1.0 / (norm * inverse);
}}

int {p}_step({p}_state *s, double t, const double reading[{P}_MEASURED], double u[{P}_INPUTS])
{{
    double x[{P}_ORDER], yd[{P}_REFERENCES], f_hat[{P}_OUTPUTS], b[{P}_INPUTS * {P}_INPUTS];
    double b_hat[{P}_INPUTS][{P}_INPUTS], w[{P}_OUTPUTS], v[{P}_INPUTS], du[{P}_INPUTS];
    double e[{P}_OUTPUTS], sv[{P}_OUTPUTS], saved[{P}_ORDER], lam_new[{n_max}], rcond;
    {g_decl}
    int i, j, r, fault = 0, good = 1;

    {p}_reference(t, yd);
    for (i = 0; i < {P}_MEASURED; i++) {{ /* a reading outside +-READING_LIMIT (NaN, inf) */
        double value = reading[i];
        if (fabs(value) <= {P}_READING_LIMIT) {{
            s->good[i] = value;
        }} else {{ /* is a fault: the state's last good value (y_d_i^(j) at the start) */
            fault = 1;
            value = isnan(s->good[i]) ? yd[{p}_reading_reference[i]] : s->good[i];
        }}
        x[i] = value;
    }}
    for (i = 0; i < {P}_ORDER; i++)
        saved[i] = s->lambda[i];
    {p}_model(x, t, g, f_hat, b);
    for (i = 0; i < {P}_OUTPUTS; i++) {{ /* w_i: Eq. 14's b_hat v of channel i alone */
        int n = {p}_order[i], o = {p}_offset[i];
        const double *y = yd + {p}_yd_offset[i];
        double e0 = 0.0, si = 0.0, lower = 0.0, lam1_n = 0.0, m_eq, sigma, reach{local_q};
        for (r = 0; r < n; r++) {{ /* e^(r) = x - y_d^(r) - lambda_1^(r), s = sum c e (Eq. 2) */
            double lam1 = 0.0, ei;
            for (j = 0; j < n; j++)
                lam1 += {p}_rows[i][r][j] * s->lambda[o + j];
            ei = x[o + r] - y[r] - lam1;
            if (r == 0)
                e0 = ei;
            else
                lower += {p}_c[i][r - 1] * ei;
            si += {p}_c[i][r] * ei;
        }}
        for (j = 0; j < n; j++)
            lam1_n += {p}_rows[i][n][j] * s->lambda[o + j];
        m_eq = -lower + y[n] + lam1_n - f_hat[i];
        sigma = si; /* s - xi, xi = 0: no chen-ge-ren state for m > 1 */
        {_switching(switching, p)}
        w[i] = m_eq - reach - {p}_k[i] * sigma;
        e[i] = e0;
        sv[i] = si;
    }}
    for (i = 0; i < {P}_INPUTS; i++)
        for (j = 0; j < {P}_INPUTS; j++)
            b_hat[i][j] = b[i * {P}_INPUTS + j];
    rcond = {p}_solve(b_hat, w, v); /* B_hat(x_k) v = w */
    s->rcond = rcond;
    if (rcond >= {P}_RCOND_MIN) {{
        for (j = 0; j < {P}_INPUTS; j++) {{
            u[j] = v[j] > {p}_u_max[j] ? {p}_u_max[j] : (v[j] < {p}_u_min[j] ? {p}_u_min[j] : v[j]);
            du[j] = u[j] - v[j];
        }}
        for (i = 0; i < {P}_OUTPUTS; i++) {{ /* lambda_i <- Phi_i lambda_i + Gamma_i (B_hat du)_i */
            int n = {p}_order[i], o = {p}_offset[i];
            double drive = b_hat[i][0] * du[0];
            for (j = 1; j < {P}_INPUTS; j++)
                drive += b_hat[i][j] * du[j];
            for (r = 0; r < n; r++) {{
                double total = 0.0;
                for (j = 0; j < n; j++)
                    total += {p}_phi_m[i][r][j] * s->lambda[o + j];
                lam_new[r] = total + {p}_gamma[i][r] * drive;
            }}
            for (r = 0; r < n; r++)
                s->lambda[o + r] = lam_new[r];
        }}
        for (j = 0; j < {P}_INPUTS; j++)
            if (!isfinite(v[j]))
                good = 0;
        for (i = 0; i < {P}_ORDER; i++)
            if (!isfinite(s->lambda[i]))
                good = 0;
    }} else {{ /* singular or ill-conditioned B_hat(x_k), or NaN: the law cannot be applied */
        good = 0;
    }}
    if (!good) {{ /* a fault: lambda before the sample, the last u (sat(0) at first) */
        fault = 1;
        for (i = 0; i < {P}_ORDER; i++)
            s->lambda[i] = saved[i];
        for (j = 0; j < {P}_INPUTS; j++) {{
            u[j] = s->good_u[j];
            s->last_v[j] = s->last_delta_u[j] = NAN;
        }}
        for (i = 0; i < {P}_OUTPUTS; i++)
            s->last_s[i] = s->last_e[i] = NAN;
    }} else {{
        for (j = 0; j < {P}_INPUTS; j++) {{
            s->last_v[j] = v[j];
            s->last_delta_u[j] = du[j];
        }}
        for (i = 0; i < {P}_OUTPUTS; i++) {{
            s->last_s[i] = sv[i];
            s->last_e[i] = e[i];
        }}
    }}
    for (j = 0; j < {P}_INPUTS; j++)
        s->good_u[j] = s->last_u[j] = u[j];
    s->faults += fault;
    s->k += 1.0;
    return fault;
}}

long {p}_faults(const {p}_state *s) {{ return (long)s->faults; }}
double {p}_last_u(const {p}_state *s, int j) {{ return s->last_u[j]; }}
double {p}_last_v(const {p}_state *s, int j) {{ return s->last_v[j]; }}
double {p}_last_delta_u(const {p}_state *s, int j) {{ return s->last_delta_u[j]; }}
double {p}_last_s(const {p}_state *s, int i) {{ return s->last_s[i]; }}
double {p}_last_e(const {p}_state *s, int i) {{ return s->last_e[i]; }}
double {p}_rcond(const {p}_state *s) {{ return s->rcond; }}
double {p}_lambda(const {p}_state *s, int q) {{ return s->lambda[q]; }}
"""
    return _header(problem, p, header_name, version), source
