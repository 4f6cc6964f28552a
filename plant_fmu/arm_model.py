"""Equations of the electro-hydraulic single arm (seed paper, eqs. 1-12), pure Python.

Standard library only: this module runs inside the FMU, in whatever interpreter the host starts.
All quantities SI, pressures gauge (Pa, relative to atmosphere), angles in rad measured from the
horizontal, valve current in mA (so that the paper's K_I = 5e-4 m/mA gives spool strokes of a few
mm). Every modelling choice is derived and justified in docs/model.md.

State vector, in this order: theta (rad), omega (rad/s), p1 (Pa), p2 (Pa), x_spool (m).
"""
import math

from slave_support.specs import ParameterError, VariableSpec, validate_values

DEG = math.pi / 180.0
# Pa, the standard atmosphere (ISO 2533): absolute pressure = gauge pressure + P_ATM. Only the
# entrained air's law needs absolute pressures (docs/model.md, "Entrained air").
P_ATM = 101325.0

PARAMETERS = (
    VariableSpec("L", "parameter", "m", 2.0, "Arm length, pivot to payload", "positive"),
    VariableSpec("l", "parameter", "m", 0.98, "Pivot to cylinder rod joint on the arm", "positive"),
    VariableSpec("l0", "parameter", "m", 0.85, "Pivot to cylinder base joint", "positive"),
    VariableSpec("alpha", "parameter", "rad", 100.0 * DEG, "Angle between base joint line and arm at theta = 0", display_unit="deg"),
    VariableSpec("m", "parameter", "kg", 20.0, "Mass of the arm (uniform rod)", "positive"),
    VariableSpec("M", "parameter", "kg", 22.0, "Payload mass at the arm tip", "nonnegative"),
    VariableSpec("g", "parameter", "m/s2", 9.81, "Gravitational acceleration", "nonnegative"),
    VariableSpec("b1", "parameter", "N.m", 2.0, "Coulomb friction torque", "nonnegative"),
    VariableSpec("b2", "parameter", "N.m.s/rad", 3.0, "Viscous friction coefficient (paper prints -3; see docs/model.md)"),
    VariableSpec("omega_coulomb", "parameter", "rad/s", 1e-3, "Velocity scale of the tanh regularisation of sign(omega) in the Coulomb friction", "positive"),
    VariableSpec("Ps", "parameter", "Pa", 315e5, "Supply pressure"),
    VariableSpec("Pr", "parameter", "Pa", 0.0, "Tank (return) pressure"),
    VariableSpec("p_vapor", "parameter", "Pa", -1e5, "Cavitation floor: no chamber pressure goes below it (gauge; -1e5 is near vacuum)"),
    VariableSpec("beta_e", "parameter", "Pa", 15e9, "Bulk modulus of the oil without air (paper prints 15e9; 1.5e9 is typical)", "positive"),
    VariableSpec("air_fraction", "parameter", "1", 0.0, "Volume fraction of undissolved air in the oil at atmospheric pressure (0 = pure oil; 0.01 = 1 %); makes the bulk modulus pressure-dependent (docs/model.md)", "nonnegative"),
    VariableSpec("air_polytropic_index", "parameter", "1", 1.0, "Polytropic index n of the entrained air, p V^n = const (1 = isothermal, 1.4 = adiabatic)", "positive"),
    VariableSpec("relief_ratio", "parameter", "1", 1.1, "Setting of the relief valves, one per chamber to tank, as a ratio over tank: they crack at Pr + relief_ratio (Ps - Pr), so the setting follows Ps and Pr (docs/model.md)", "positive"),
    VariableSpec("relief_capacity", "parameter", "1", 1.0, "Flow gain of each relief valve as a multiple of the one sized from the model (1: it passes the servo valve's flow at 200 mA across Ps plus the piston's displacement at the valve's top speed at 10 % override, docs/model.md); 0 = no relief", "nonnegative"),
    VariableSpec("A1", "parameter", "m2", 0.002, "Piston area, head side", "positive"),
    VariableSpec("A2", "parameter", "m2", 0.001, "Annulus area, rod side", "positive"),
    VariableSpec("V0", "parameter", "m3", 5e-4, "Dead volume of each chamber", "positive"),
    VariableSpec("L0", "parameter", "m", 1.0, "Cylinder stroke", "positive"),
    VariableSpec("theta_mid_stroke", "parameter", "rad", 22.5 * DEG, "Arm angle at which the piston is at mid-stroke (places the stroke on the geometry)", display_unit="deg"),
    VariableSpec("Clm", "parameter", "m3/(s.Pa)", 2e-12, "Internal leakage coefficient of the cylinder", "nonnegative"),
    VariableSpec("kq", "parameter", "m2/(s.Pa0.5)", 1.5370e-5, "Flow gain of the servo valve: Q = kq sqrt(dp) x_spool", "positive"),
    VariableSpec("p_laminar", "parameter", "Pa", 1e4, "Pressure drop below which the orifice flow is taken linear in dp (regularises sqrt at dp = 0)", "positive"),
    VariableSpec("K_I", "parameter", "m/mA", 5e-4, "Servo valve gain: spool displacement per valve current", "positive"),
    VariableSpec("tau_v", "parameter", "s", 0.0025, "Servo valve time constant", "positive"),
    VariableSpec("k_stop", "parameter", "N/m", 1e8, "Stiffness of the piston end stops", "positive"),
    VariableSpec("c_stop", "parameter", "N.s/m", 1e5, "Damping of the piston end stops", "nonnegative"),
)

INITIAL_STATE = (
    VariableSpec("theta0", "parameter", "rad", 15.0 * DEG, "Initial arm angle", display_unit="deg"),
    VariableSpec("omega0", "parameter", "rad/s", 0.0, "Initial arm angular velocity"),
    VariableSpec("p1_0", "parameter", "Pa", 200e5, "Initial head-side chamber pressure"),
    VariableSpec("p2_0", "parameter", "Pa", 300e5, "Initial rod-side chamber pressure"),
    VariableSpec("x_spool0", "parameter", "m", 0.0, "Initial spool displacement"),
)

STATE_NAMES = ("theta", "omega", "p1", "p2", "x_spool")


def default_parameters() -> dict:
    """The paper's nominal parameters (with b2 = +3 N.m.s/rad) and initial state, by name."""
    return {spec.name: spec.start for spec in PARAMETERS + INITIAL_STATE}


def make_cylinder_kinematics(params: dict, retracted: float = None):
    """Return kinematics(theta) -> (y in m, dy/dtheta in m/rad, x in m) at arm angle theta (rad):
    eq. (6)'s cylinder length, the lever arm of its force about the pivot, and the piston
    position from the retracted end, x = y - y_retracted (not clamped). The one home of eq. (6):
    the right-hand side, the RK4 step bounds and cylinder_geometry call it. ``retracted``: the
    retracted length (m), default retracted_length(params) (which passes its own, to find it)."""
    l, l0, alpha = params["l"], params["l0"], params["alpha"]
    ll0_2 = 2.0 * l * l0
    ll0 = l * l0
    ysq = l * l + l0 * l0
    y_min = retracted_length(params) if retracted is None else retracted
    sqrt, cos, sin = math.sqrt, math.cos, math.sin

    def cylinder_kinematics(theta):
        phase = theta + alpha
        y = sqrt(ysq - ll0_2 * cos(phase))
        return y, ll0 * sin(phase) / y, y - y_min

    return cylinder_kinematics


def cylinder_geometry(params: dict, theta: float) -> tuple:
    """(y in m, dy/dtheta in m/rad, d2y/dtheta2 in m/rad2) at arm angle theta (rad), eq. (6):
    the cylinder length, the lever arm of its force about the pivot, and that lever's slope
    (which the controller's derivative of the desired load pressure needs)."""
    y, lever, _ = make_cylinder_kinematics(params, 0.0)(theta)
    return y, lever, (params["l"] * params["l0"] * math.cos(theta + params["alpha"]) - lever * lever) / y


def cylinder_length(params: dict, theta: float) -> float:
    """Joint-to-joint cylinder length y (m) at arm angle theta (rad), eq. (6)."""
    return cylinder_geometry(params, theta)[0]


def cylinder_lever(params: dict, theta: float) -> float:
    """dy/dtheta (m/rad): the lever arm of the cylinder force about the pivot."""
    return cylinder_geometry(params, theta)[1]


def cylinder_lever_derivative(params: dict, theta: float) -> float:
    """d2y/dtheta2 (m/rad2)."""
    return cylinder_geometry(params, theta)[2]


def retracted_length(params: dict) -> float:
    """Cylinder length y (m) at piston position x = 0: the stroke is centred on theta_mid_stroke."""
    return make_cylinder_kinematics(params, 0.0)(params["theta_mid_stroke"])[0] - 0.5 * params["L0"]


def piston_position(params: dict, theta: float) -> float:
    """Piston displacement x (m) from the retracted end; x = y - y_retracted (not clamped)."""
    return cylinder_length(params, theta) - retracted_length(params)


# Past an end stop the piston keeps moving with the rod (the stop is a stiff spring) and shrinks
# a chamber below its dead volume V0. Floor: the smallest chamber volume, as a fraction of V0,
# that keeps the pressure equation finite; reaching it takes a stop force of about
# 0.9 V0 / A k_stop (2e7 N with the defaults, 350 times the largest cylinder force Ps A1).
MIN_VOLUME_FRACTION = 0.1


def make_chamber_volumes(params: dict):
    """Return volumes(x) -> (V1, V2) in m3, eq. (12), at piston position x (m, not clamped: past a
    stop a chamber shrinks below V0), each held at or above MIN_VOLUME_FRACTION V0 (a NaN volume
    too). The one home of eq. (12)'s volumes: the right-hand side, the RK4 step bounds and
    chamber_volumes call it."""
    V0, A1, A2, L0 = params["V0"], params["A1"], params["A2"], params["L0"]
    V_floor = MIN_VOLUME_FRACTION * V0

    def volumes(x):
        V1 = V0 + A1 * x
        V2 = V0 + A2 * (L0 - x)
        return (V1 if V1 > V_floor else V_floor), (V2 if V2 > V_floor else V_floor)

    return volumes


def chamber_volumes(params: dict, x: float) -> tuple:
    """(V1, V2) in m3 at piston position x (m): make_chamber_volumes's."""
    return make_chamber_volumes(params)(x)


def make_orifice(params: dict):
    """Return orifice(dp) -> the root term g (Pa^0.5) of the servo valve's orifice flow
    q = kq g x_spool, eq. (11), across the pressure drop dp (Pa): a signed square root (the flow
    reverses, rather than becoming NaN, when a pressure leaves [Pr, Ps]), linear below p_laminar
    so that the slope stays finite at dp = 0."""
    p_lam = params["p_laminar"]
    inv_sqrt_p_lam = 1.0 / math.sqrt(p_lam)
    sqrt = math.sqrt

    def orifice(dp):
        return sqrt(dp) if dp >= p_lam else (-sqrt(-dp) if dp <= -p_lam else dp * inv_sqrt_p_lam)

    return orifice


def make_arm_acceleration(params: dict):
    """Return arm_acceleration(theta, lever, cylinder_force, friction, tau_ext) -> the arm's
    angular acceleration (rad/s2), eq. (14b): the cylinder's force (N, the oil's and the end
    stop's) on its lever (m/rad), less gravity at theta (rad) and the friction torque (N.m), plus
    the external torque tau_ext (N.m), over the inertia C1."""
    C1, C2 = inertia_and_gravity(params)
    inv_C1 = 1.0 / C1
    cos = math.cos

    def arm_acceleration(theta, lever, cylinder_force, friction, tau_ext):
        return (cylinder_force * lever - C2 * cos(theta) - friction + tau_ext) * inv_C1

    return arm_acceleration


def make_chamber_inflows(params: dict):
    """Return inflows(q1, q2, y_dot, p1, p2) -> (net inflow of chamber 1, of chamber 2, relief
    flow) in m3/s: continuity, eq. (12), of the valve's flows q1 (into chamber 1) and q2 (out of
    chamber 2) (m3/s), the piston's velocity y_dot (m/s), the internal leakage at the chamber
    pressures p1, p2 (Pa) and the relief valves, one per chamber to tank (closed up to the
    setting, then linear: docs/model.md); the relief flow is the two valves' sum."""
    A1, A2, Clm = params["A1"], params["A2"], params["Clm"]
    p_relief, k_relief = relief_setting(params), relief_gain(params)

    def chamber_inflows(q1, q2, y_dot, p1, p2):
        leak = Clm * (p1 - p2)
        # Closed, the 0.0 taken off below changes no bit.
        q_relief1 = k_relief * (p1 - p_relief) if p1 > p_relief else 0.0
        q_relief2 = k_relief * (p2 - p_relief) if p2 > p_relief else 0.0
        return q1 - A1 * y_dot - leak - q_relief1, A2 * y_dot - q2 + leak - q_relief2, q_relief1 + q_relief2

    return chamber_inflows


def make_pressure_rate(params: dict):
    """Return pressure_rate(beta, V, inflow, p) -> dp/dt (Pa/s) of a chamber of volume V (m3) at
    pressure p (Pa) with the bulk modulus beta (Pa) and the net oil inflow (m3/s), eq. (12), held
    at 0 at the cavitation floor p_vapor while the chamber would expand further."""
    p_vapor = params["p_vapor"]

    def pressure_rate(beta, V, inflow, p):
        rate = beta / V * inflow
        return 0.0 if p <= p_vapor and rate < 0.0 else rate

    return pressure_rate


def inertia_and_gravity(params: dict) -> tuple:
    """(C1 in kg.m2, C2 in N.m) of eq. (15): arm inertia and gravity torque amplitude."""
    L = params["L"]
    return (params["M"] + params["m"] / 3.0) * L * L, (params["M"] + params["m"] / 2.0) * params["g"] * L


# mA: the current at which the relief valves are sized, the controllers' current limit i_max
# (docs/controller.md): the largest flow the servo valve can be commanded to pass.
RELIEF_SIZING_CURRENT_MA = 200.0
# The relief passes its sizing flow at this override, a fraction of the setting over tank.
RELIEF_SIZING_OVERRIDE = 0.1


def relief_setting(params: dict) -> float:
    """Cracking pressure (Pa, gauge) of each chamber's relief valve: Pr + relief_ratio (Ps - Pr)."""
    return params["Pr"] + params["relief_ratio"] * (params["Ps"] - params["Pr"])


def relief_sizing_flow(params: dict) -> float:
    """The flow (m3/s) a relief valve is sized to pass (docs/model.md, "Pressure relief"): the
    servo valve's flow at RELIEF_SIZING_CURRENT_MA across the whole supply, kq K_I i sqrt(Ps - Pr),
    plus the piston's displacement into the compressed chamber at the fastest speed that flow
    can drive the piston, all of it into the smaller area: A_big v = (A_big / A_small) q_valve."""
    q_valve = params["kq"] * params["K_I"] * RELIEF_SIZING_CURRENT_MA * math.sqrt(params["Ps"] - params["Pr"])
    A1, A2 = params["A1"], params["A2"]
    return q_valve * (1.0 + max(A1, A2) / min(A1, A2))


def relief_gain(params: dict) -> float:
    """Flow gain k_relief (m3/(s.Pa)) of each relief valve, q = k_relief (p - setting) above its
    setting: relief_capacity times the gain that passes relief_sizing_flow at
    RELIEF_SIZING_OVERRIDE of the setting over tank."""
    if params["relief_capacity"] == 0.0:
        return 0.0
    margin = RELIEF_SIZING_OVERRIDE * (relief_setting(params) - params["Pr"])
    return params["relief_capacity"] * relief_sizing_flow(params) / margin


def mid_stroke_lever_and_volumes(params: dict) -> tuple:
    """(J m/rad, V1 m3, V2 m3) at the angle where the piston is at mid-stroke (theta_mid_stroke):
    the lever of eq. (6) and the chamber volumes of eq. (12) at x = L0/2."""
    _, lever, _ = cylinder_geometry(params, params["theta_mid_stroke"])
    half = 0.5 * params["L0"]
    return lever, params["V0"] + params["A1"] * half, params["V0"] + params["A2"] * half


def hydraulic_stiffness(params: dict, beta_e: float) -> float:
    """K_h (N.m/rad): the torque per radian of the arm on its two oil columns at mid-stroke, valve
    closed, K_h = beta_e J^2 (A1^2/V1 + A2^2/V2) (beta_e in Pa): eq. (12)'s pressure changes
    dp1 = -beta_e A1 J dtheta / V1, dp2 = beta_e A2 J dtheta / V2 times eq. (14b)'s lever."""
    J, V1, V2 = mid_stroke_lever_and_volumes(params)
    return beta_e * J * J * (params["A1"] ** 2 / V1 + params["A2"] ** 2 / V2)


def hydraulic_natural_frequency(params: dict, beta_e: float) -> float:
    """omega_h (rad/s) of the arm on its two oil columns at mid-stroke, valve closed:
    omega_h^2 = K_h / C1 = beta_e J^2 (A1^2/V1 + A2^2/V2) / C1 (beta_e in Pa)."""
    C1, _ = inertia_and_gravity(params)
    return math.sqrt(hydraulic_stiffness(params, beta_e) / C1)


def spool_decay(params: dict, dt: float) -> float:
    """The share (1) of the spool's offset from its target left after dt (s): the servo valve's
    first-order lag, exp(-dt / tau_v)."""
    return math.exp(-dt / params["tau_v"])


def spool_after_held_current(params: dict, x_spool: float, i_valve: float, dt: float, decay: float = None) -> float:
    """The spool position (m) dt (s) after x_spool (m) with i_valve (mA) held: the servo valve's
    first-order lag, dx/dt = (K_I i_valve - x) / tau_v, solved exactly. decay = spool_decay(params,
    dt) where the caller keeps it (a controller stepping by one period), else computed here."""
    if decay is None:
        decay = spool_decay(params, dt)
    return x_spool * decay + params["K_I"] * i_valve * (1.0 - decay)


def metering_pressure_drop(params: dict, p_load: float, extending: bool) -> float:
    """dp (Pa) such that the valve's head-side flow at a steady piston speed is kq sqrt(dp / (1 + r^3)) x_v,
    r = A2/A1, with load pressure p_load = p1 - r p2 (Pa), both orifices of eq. (11) open by x_v:
    extending, q1 = A1 v through Ps -> p1 and q2 = A2 v = r q1 through p2 -> Pr give
    (Ps - p1) + r (p2 - Pr) = Ps - r Pr - p_load = (1 + r^3) (q1 / (kq x_v))^2;
    retracting, p1 -> Pr and Ps -> p2 give p_load + r Ps - Pr. Returned as the sum (the load's
    pressure drop), held at or above p_laminar (a load the valve cannot drive gets the laminar slope)."""
    r = params["A2"] / params["A1"]
    Ps, Pr = params["Ps"], params["Pr"]
    dp = Ps - r * Pr - p_load if extending else p_load + r * Ps - Pr
    return max(dp, params["p_laminar"])


def spool_for_velocity(params: dict, theta: float, omega: float, p_load: float, dp_leak: float = 0.0) -> float:
    """x_v (m) that makes the valve's steady flow move the arm at omega (rad/s) at angle theta (rad)
    against the load pressure p_load (Pa), with the internal leakage at the chambers' difference
    dp_leak = p1 - p2 (Pa), compressibility left out (eq. 12 with dp1/dt = 0):
    x_v = (A1 J omega + Clm dp_leak) sqrt(1 + r^3) / (kq sqrt(dp)), dp of metering_pressure_drop."""
    r = params["A2"] / params["A1"]
    flow = params["A1"] * cylinder_lever(params, theta) * omega + params["Clm"] * dp_leak  # m3/s into the head side
    dp = metering_pressure_drop(params, p_load, flow >= 0.0)
    return flow * math.sqrt(1.0 + r ** 3) / (params["kq"] * math.sqrt(dp))


def holding_load_pressure(params: dict, theta: float, alpha: float = 0.0) -> float:
    """p_L = p1 - r p2 (Pa) that gives the arm the angular acceleration alpha (rad/s2) at theta
    (rad), friction left out: eq. (14b), A1 J p_L = C1 alpha + C2 cos theta."""
    C1, C2 = inertia_and_gravity(params)
    return (C1 * alpha + C2 * math.cos(theta)) / (params["A1"] * cylinder_lever(params, theta))


def metered_accelerations(params: dict, p_margin: float, derating: float, payload_margin: float = 0.0) -> dict:
    """{+1: (accel, decel), -1: (accel, decel)} in rad/s2 for a move up (+1, the piston extending)
    and down (-1): the arm accelerations that the load pressure can give, away from the one that
    holds the arm at mid-stroke, with both chambers at least p_margin (Pa gauge) and no chamber
    above the supply, in the valve's steady metering (both orifices at the same opening x:
    Ps - p1 = (A1/A2)^2 (p2 - Pr) when extending, p1 - Pr = (A1/A2)^2 (Ps - p2) when retracting),
    times derating in (0, 1] for what the steady view leaves out (compressibility, the valve lag,
    the loop's own transient), for a payload up to (1 + payload_margin) times the model's M (a
    heavier arm has less of both to spare). Values <= 0 mean the arm cannot be held or moved that way."""
    Ps, Pr, A1, A2 = params["Ps"], params["Pr"], params["A1"], params["A2"]
    ratio, area_ratio_sq = A2 / A1, (A1 / A2) ** 2
    theta = params["theta_mid_stroke"]
    _, J, _ = cylinder_geometry(params, theta)
    C1, C2 = inertia_and_gravity(dict(params, M=params["M"] * (1.0 + payload_margin)))
    p_hold = C2 * math.cos(theta) / (A1 * J)
    to_accel = derating * A1 * J / C1  # rad/s2 per Pa of load pressure
    # Extending: p_L = p1 - r p2 is largest with p2 at the margin, smallest with p1 at it.
    ext_max = (Ps - area_ratio_sq * (p_margin - Pr)) - ratio * p_margin
    ext_min = p_margin - ratio * (Pr + (Ps - p_margin) / area_ratio_sq)
    # Retracting: largest with p1 at the supply (no intensification counted on), smallest with p1 at the margin.
    ret_max = Ps - ratio * (Ps - (Ps - Pr) / area_ratio_sq)
    ret_min = p_margin - ratio * (Ps - (p_margin - Pr) / area_ratio_sq)
    return {1: ((ext_max - p_hold) * to_accel, (p_hold - ext_min) * to_accel),
            -1: ((p_hold - ret_min) * to_accel, (ret_max - p_hold) * to_accel)}


def validate_parameters(params: dict) -> None:
    """Raise ParameterError naming the first non-physical parameter or initial state."""
    validate_values(PARAMETERS + INITIAL_STATE, params)
    if not params["Ps"] > params["Pr"]:
        raise ParameterError("Ps", params["Ps"], f"supply pressure must exceed tank pressure Pr = {params['Pr']!r}")
    if not params["p_vapor"] <= params["Pr"]:
        raise ParameterError("p_vapor", params["p_vapor"], f"cavitation floor must not exceed tank pressure Pr = {params['Pr']!r}")
    y_min = retracted_length(params)
    if not y_min > 0:
        raise ParameterError("theta_mid_stroke", params["theta_mid_stroke"], f"places the retracted cylinder length at {y_min!r} m, which is not positive")
    x0 = piston_position(params, params["theta0"])
    if not 0.0 <= x0 <= params["L0"]:
        raise ParameterError("theta0", params["theta0"], f"puts the piston at x = {x0:.6g} m, outside the stroke [0, {params['L0']!r}] m")
    for name in ("p1_0", "p2_0"):
        if params[name] < params["p_vapor"]:
            raise ParameterError(name, params[name], f"is below the cavitation floor p_vapor = {params['p_vapor']!r} Pa")
    if not params["air_fraction"] < 1.0:
        raise ParameterError("air_fraction", params["air_fraction"], "must be below 1 (it is the air's share of the oil's volume)")
    if params["air_fraction"] > 0.0 and not params["p_vapor"] > -P_ATM:
        raise ParameterError("p_vapor", params["p_vapor"], f"must be above absolute vacuum (-{P_ATM!r} Pa gauge) when air_fraction > 0: "
                             "the entrained air's bulk modulus is its absolute pressure")


def make_effective_bulk_modulus(params: dict):
    """Return beta_eff(p) in Pa for a chamber at gauge pressure p (Pa), or None with no entrained air
    (air_fraction = 0: the oil's beta_e at every pressure, and make_derivatives takes it as is).

    Oil with a volume fraction eps of undissolved air at atmospheric pressure (Merritt 1967; the
    form of the MathWorks Hydraulic Fluid block; docs/model.md derives it): per unit volume of the
    mixture at atmosphere the oil keeps its volume 1 - eps and the air, p V^n = const, takes
    r = eps (P_ATM / P)^(1/n) at the absolute pressure P, so
        beta_eff = -V dP/dV = (1 - eps + r) / ((1 - eps) / beta_e + r / (n P)).
    P is held at the cavitation floor's, p_vapor + P_ATM > 0 (validate_parameters), below it
    (an integrator's trial state may go there): beta_eff stays finite and positive.
    """
    eps = params["air_fraction"]
    if eps == 0.0:
        return None
    liquid = 1.0 - eps
    liquid_compliance = liquid / params["beta_e"]
    n = params["air_polytropic_index"]
    inv_n = 1.0 / n
    p_floor = params["p_vapor"]

    def effective_bulk_modulus(p):
        p_abs = (p if p > p_floor else p_floor) + P_ATM
        air = eps * (P_ATM / p_abs) ** inv_n
        return (liquid + air) / (liquid_compliance + air / (n * p_abs))

    return effective_bulk_modulus


def make_derivatives(params: dict):
    """Return f(state, i_valve_mA, tau_ext_Nm, details=False) -> d(state)/dt for the ODE integrators.

    The constants are bound once as closure locals because f is the innermost loop of every run.
    With details=True f returns (derivatives, dict of the intermediate quantities) instead.
    """
    kinematics = make_cylinder_kinematics(params)
    volumes = make_chamber_volumes(params)
    orifice = make_orifice(params)
    arm_acceleration = make_arm_acceleration(params)
    inflows = make_chamber_inflows(params)
    pressure_rate = make_pressure_rate(params)
    b1, b2, w_coulomb = params["b1"], params["b2"], params["omega_coulomb"]
    Ps, Pr = params["Ps"], params["Pr"]
    beta, A1, A2, L0 = params["beta_e"], params["A1"], params["A2"], params["L0"]
    kq, K_I, inv_tau_v = params["kq"], params["K_I"], 1.0 / params["tau_v"]
    k_stop, c_stop = params["k_stop"], params["c_stop"]
    # None without entrained air: then both chambers use beta_e itself (the numbers of the plant
    # before air was modelled, bit for bit, at the cost of one test per call).
    bulk_modulus = make_effective_bulk_modulus(params)
    tanh = math.tanh

    def derivatives(state, i_valve, tau_ext, details=False):
        theta, omega, p1, p2, xv = state
        y, lever, x = kinematics(theta)
        y_dot = lever * omega
        # End stops: a stiff spring-damper pushing the piston back into the stroke (no sticking).
        if x < 0.0:
            f_stop = -k_stop * x - c_stop * y_dot
            f_stop = f_stop if f_stop > 0.0 else 0.0
        elif x > L0:
            f_stop = -k_stop * (x - L0) - c_stop * y_dot
            f_stop = f_stop if f_stop < 0.0 else 0.0
        else:
            f_stop = 0.0
        # The piston moves with the rod, past a stop too: the chambers see every bit of its
        # motion, so the oil force does no work that the oil does not pay for (docs/model.md).
        V1, V2 = volumes(x)
        # Orifice flows, eq. (11), across the drops the spool's direction opens.
        if xv >= 0.0:
            dp1, dp2 = Ps - p1, p2 - Pr
        else:
            dp1, dp2 = p1 - Pr, Ps - p2
        q1 = kq * orifice(dp1) * xv
        q2 = kq * orifice(dp2) * xv
        force = p1 * A1 - p2 * A2
        friction = b1 * tanh(omega / w_coulomb) + b2 * omega
        omega_dot = arm_acceleration(theta, lever, force + f_stop, friction, tau_ext)
        # Net oil flow into each chamber, eq. (12), with the piston velocity y' (x = y - y_retracted).
        inflow1, inflow2, q_relief = inflows(q1, q2, y_dot, p1, p2)
        if bulk_modulus is None:
            beta1, beta2 = beta, beta
        else:  # entrained air: each chamber's bulk modulus at its own pressure
            beta1, beta2 = bulk_modulus(p1), bulk_modulus(p2)
        p1_dot = pressure_rate(beta1, V1, inflow1, p1)
        p2_dot = pressure_rate(beta2, V2, inflow2, p2)
        xv_dot = (K_I * i_valve - xv) * inv_tau_v
        rates = (omega, omega_dot, p1_dot, p2_dot, xv_dot)
        if not details:
            return rates
        return rates, {
            "y_cyl": y, "x_cyl": x, "lever": lever, "q1": q1, "q2": q2, "force": force,
            "p_load": p1 - A2 / A1 * p2, "V1": V1, "V2": V2, "friction": friction, "f_stop": f_stop,
            "q_relief": q_relief,
        }

    return derivatives


# Stability limits of the classical RK4 for a linear mode h*lambda: on the negative real axis
# (a decaying mode) |h lambda| <= 2.785, on the imaginary axis (an undamped oscillation) 2 sqrt(2).
RK4_REAL_LIMIT = 2.785
RK4_IMAGINARY_LIMIT = 2.0 * math.sqrt(2.0)


# The fast modes whose stable RK4 steps make_rk4_mode_bounds gives, in its order.
RK4_MODES = ("hydraulic", "chamber1", "chamber2", "valve")


def make_rk4_step_bounds(params: dict):
    """Return bounds(state) -> {mode: the largest stable RK4 step (s) for that fast mode of the
    model linearised at the state}; the smallest is the bound (docs/model.md, "Integration
    between communication points"). The modes: make_rk4_mode_bounds."""
    mode_bounds = make_rk4_mode_bounds(params)
    return lambda state: dict(zip(RK4_MODES, mode_bounds(state)))


def make_rk4_mode_bounds(params: dict):
    """Return bounds(state) -> the largest stable RK4 step (s) of each fast mode of the model
    linearised at the state, a tuple in RK4_MODES's order; the smallest is the bound. An
    estimate: each mode alone, as if the others were frozen. (A tuple: the integrator checks
    every step with it, and a dict and min over its keys cost about as much again.)

    hydraulic: the oil springs beta_i A_i^2 / V_i of both chambers (N/m; plus the end stop's
        k_stop past a stop) against the arm's inertia seen at the piston, C1 / lever^2: omega_n^2
        = (sum beta_i A_i^2 / V_i) lever^2 / C1, stable for h <= 2 sqrt(2) / omega_n.
    chamber1, chamber2: each chamber's pressure decays at beta_i / V_i times its linearised
        outflow conductance: its orifice, kq |x_v| / (2 sqrt|dp|) (kq |x_v| / sqrt(p_laminar) in
        the laminar band), the leakage Clm, and its relief valve's k_relief while at or above the
        setting; stable for h <= 2.785 / rate.
    valve: the spool's first-order lag, h <= 2.785 tau_v.
    beta_i is the bulk modulus at the chamber's pressure (entrained air softens it)."""
    A1, A2, L0, k_stop = params["A1"], params["A2"], params["L0"], params["k_stop"]
    Ps, Pr, kq, Clm = params["Ps"], params["Pr"], params["kq"], params["Clm"]
    p_lam = params["p_laminar"]
    laminar_slope = 1.0 / math.sqrt(p_lam)
    inv_C1 = 1.0 / inertia_and_gravity(params)[0]
    setting, k_relief = relief_setting(params), relief_gain(params)
    bulk_modulus = make_effective_bulk_modulus(params)
    beta_e = params["beta_e"]
    valve = RK4_REAL_LIMIT * params["tau_v"]
    kinematics, volumes = make_cylinder_kinematics(params), make_chamber_volumes(params)
    sqrt = math.sqrt

    def chamber(beta, V, p, dp, xv):
        slope = laminar_slope if abs(dp) < p_lam else 0.5 / math.sqrt(abs(dp))
        rate = beta / V * (kq * abs(xv) * slope + Clm + (k_relief if p >= setting else 0.0))
        return RK4_REAL_LIMIT / rate if rate > 0.0 else math.inf

    def bounds(state):
        theta, omega, p1, p2, xv = state
        _, lever, x = kinematics(theta)
        V1, V2 = volumes(x)
        beta1 = beta_e if bulk_modulus is None else bulk_modulus(p1)
        beta2 = beta_e if bulk_modulus is None else bulk_modulus(p2)
        stiffness = beta1 * A1 * A1 / V1 + beta2 * A2 * A2 / V2 + (k_stop if (x < 0.0 or x > L0) else 0.0)
        omega_n = sqrt(stiffness * lever * lever * inv_C1)
        if xv >= 0.0:
            dp1, dp2 = Ps - p1, p2 - Pr
        else:
            dp1, dp2 = p1 - Pr, Ps - p2
        return (RK4_IMAGINARY_LIMIT / omega_n if omega_n > 0.0 else math.inf,
                chamber(beta1, V1, p1, dp1, xv), chamber(beta2, V2, p2, dp2, xv), valve)

    return bounds


# The quantities a plant publishes beside its state, in the order make_published_quantities gives.
PUBLISHED_QUANTITIES = ("y_cyl", "x_cyl", "p_load", "force", "q1", "q2", "f_stop", "q_relief")


def make_published_quantities(params: dict):
    """Return g(state) -> the PUBLISHED_QUANTITIES at that state: the details of make_derivatives's
    f, which is their one source (none of them depends on the inputs). The native kernel
    (plant_fmu/native_kernel.py) computes them in C from the same function."""
    derivatives = make_derivatives(params)

    def published(state):
        details = derivatives(state, 0.0, 0.0, True)[1]
        return tuple([details[name] for name in PUBLISHED_QUANTITIES])

    return published


def initial_state(params: dict) -> tuple:
    """State vector at t = 0 from the initial-state parameters."""
    return (params["theta0"], params["omega0"], params["p1_0"], params["p2_0"], params["x_spool0"])


def clamp_to_floor(params: dict, state: tuple) -> tuple:
    """Keep the pressures at or above the cavitation floor after an integration step."""
    theta, omega, p1, p2, xv = state
    floor = params["p_vapor"]
    if p1 >= floor and p2 >= floor:
        return state
    return (theta, omega, max(p1, floor), max(p2, floor), xv)
