"""Physical properties of the plant that hold for every state, checked with hypothesis (issue 14).

The energy, the equilibrium and the mirror symmetry below are worked out by hand from the
paper's equations (docs/model.md); plant_fmu only supplies the rates being judged. Example
counts are modest and the search is derandomized, so the file is fast and gives the same
verdict on every run.

Energy with the valve closed, no leakage and no relief flow (relief_capacity = 0: a relief valve, like
the leakage, lets oil out of the closed volume this energy is about). Along the dynamics each chamber keeps
ln V + p / beta constant (linear compressibility), so the work the oil does on the piston,
p A v, is the decrease of E_oil = -(p + beta) V: d/dt[-(p + beta) V] = -p' V - (p + beta) V' and
p' V = -beta V'. Hence E = C1 w^2 / 2 + C2 sin(theta) - sum (p + beta) V (+ k d^2 / 2 past an end
stop) obeys dE/dt = -omega T_f(omega) - c y'^2 (stop damping) <= 0; at the cavitation floor
the held pressure makes dE/dt = -beta A |v| lower still.
"""
import math

import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from plant_fmu import arm_model
from plant_fmu.arm_integration import ArmIntegrator
from test_plant_equations import hand_lever, hand_y

DEG = math.pi / 180.0
FAST = settings(max_examples=80, derandomize=True, deadline=None, database=None)
SLOW = settings(max_examples=6, derandomize=True, deadline=None, database=None)


def plant(**changes):
    params = arm_model.default_parameters()
    params.update(changes)
    return params


def by_hand(params, theta, omega):
    """Geometry, stroke position and inertia of eqs. (6), (12), (15), from the parameters."""
    l, l0, alpha, L0 = params["l"], params["l0"], params["alpha"], params["L0"]
    y = hand_y(l, l0, theta + alpha)
    lever = hand_lever(l, l0, theta + alpha)
    x = y - (hand_y(l, l0, params["theta_mid_stroke"] + alpha) - 0.5 * L0)
    C1 = (params["M"] + params["m"] / 3.0) * params["L"] ** 2
    C2 = (params["M"] + params["m"] / 2.0) * params["g"] * params["L"]
    V1 = params["V0"] + params["A1"] * x   # the piston moves with the rod, past a stop too
    V2 = params["V0"] + params["A2"] * (L0 - x)
    v_piston = lever * omega
    past_stop = x - min(max(x, 0.0), L0)  # < 0 past the retracted stop, > 0 past the extended one
    return dict(y=y, lever=lever, x=x, C1=C1, C2=C2, V1=V1, V2=V2, v_piston=v_piston, past_stop=past_stop)


def energy(params, state):
    """Mechanical + oil compressibility + end-stop spring energy (J, up to a constant)."""
    theta, omega, p1, p2, _ = state
    h = by_hand(params, theta, omega)
    beta = params["beta_e"]
    return (0.5 * h["C1"] * omega ** 2 + h["C2"] * math.sin(theta)
            - (p1 + beta) * h["V1"] - (p2 + beta) * h["V2"] + 0.5 * params["k_stop"] * h["past_stop"] ** 2)


def power(params, state):
    """dE/dt (W) along the plant's own rates at this state."""
    theta, omega, p1, p2, _ = state
    _, omega_dot, p1_dot, p2_dot, _ = arm_model.make_derivatives(params)(state, 0.0, 0.0)
    h = by_hand(params, theta, omega)
    beta, A1, A2 = params["beta_e"], params["A1"], params["A2"]
    mechanical = h["C1"] * omega * omega_dot + h["C2"] * math.cos(theta) * omega
    oil = (-p1_dot * h["V1"] - (p1 + beta) * A1 * h["v_piston"]
           - p2_dot * h["V2"] + (p2 + beta) * A2 * h["v_piston"])
    stop = params["k_stop"] * h["past_stop"] * h["lever"] * omega
    # Round-off: the beta terms cancel pairwise; each is up to beta A |v| (about 5e7 W here).
    round_off = 1e-13 * beta * (A1 + A2) * abs(h["v_piston"]) + 1e-9
    return mechanical + oil + stop, round_off


def friction_by_hand(params, omega):
    return params["b1"] * math.tanh(omega / params["omega_coulomb"]) + params["b2"] * omega


pressures = st.floats(0.0, 35e6)
speeds = st.floats(-3.0, 3.0)


@FAST
@given(theta=st.floats(-20 * DEG, 75 * DEG), omega=speeds, p1=pressures, p2=pressures,
       b1=st.floats(0.0, 10.0), b2=st.floats(-10.0, 10.0), M=st.floats(0.0, 60.0))
def test_closed_valve_power_is_minus_the_friction_power(theta, omega, p1, p2, b1, b2, M):
    """Inside the stroke, valve closed, no leakage: the oil and gravity exchange energy with
    the arm without loss or gain; only friction changes E: dE/dt = -omega T_f(omega) exactly,
    whatever the sign of b2 (the identity checks every conservative term's sign and factor)."""
    params = plant(Clm=0.0, relief_capacity=0.0, b1=b1, b2=b2, M=M)
    p, round_off = power(params, (theta, omega, p1, p2, 0.0))
    assert p == pytest.approx(-omega * friction_by_hand(params, omega), abs=round_off)


@FAST
@given(theta=st.floats(-45 * DEG, 80 * DEG), omega=speeds,
       p1=st.one_of(st.just(-1e5), pressures), p2=st.one_of(st.just(-1e5), pressures),
       b1=st.floats(0.0, 10.0), b2=st.floats(0.0, 10.0), c_stop=st.floats(0.0, 1e6),
       L0=st.sampled_from([1.0, 0.3]))
def test_closed_valve_energy_never_grows(theta, omega, p1, p2, b1, b2, c_stop, L0):
    """The same with the end stops (both reachable with L0 = 0.3 m) and the cavitation floor,
    and dissipative friction b1, b2 >= 0 (the model's default b2 = +3): dE/dt <= 0."""
    params = plant(Clm=0.0, relief_capacity=0.0, b1=b1, b2=b2, c_stop=c_stop, L0=L0)
    # At most 5 cm into a stop (a stop force of 5e6 N, 80 times the largest cylinder force):
    # far above the volume floor of the model.
    assume(abs(by_hand(params, theta, omega)["past_stop"]) <= 0.05)
    p, round_off = power(params, (theta, omega, p1, p2, 0.0))
    assert p <= round_off


@SLOW
@given(theta0=st.floats(-10 * DEG, 60 * DEG), p1_0=st.floats(5e6, 25e6), p2_0=st.floats(5e6, 25e6),
       b1=st.sampled_from([0.0, 2.0]), b2=st.floats(1.0, 10.0))
def test_integrated_energy_never_grows(theta0, p1_0, p2_0, b1, b2):
    """Integrated for 0.1 s from a state that is not balanced (the arm rings on the oil
    column at about 60 Hz): E never rises by more than the integration error."""
    params = plant(Clm=0.0, relief_capacity=0.0, b1=b1, b2=b2, theta0=theta0, p1_0=p1_0, p2_0=p2_0)
    arm = ArmIntegrator(params, rtol=1e-10)
    before = energy(params, arm.state)
    for _ in range(20):
        arm.advance(0.005, 0.0, 0.0)
        now = energy(params, arm.state)
        assert now <= before + 1e-6
        before = now


@FAST
@given(p1=st.floats(1.0, 315e5 - 1.0), p2=st.floats(1.0, 315e5 - 1.0), xv=st.floats(1e-6, 5e-3),
       Pr=st.sampled_from([0.0, 5e5]))
def test_flow_reverses_with_the_valve(p1, p2, xv, Pr):
    """Chamber pressures between tank and supply: the head-side flow and the rod-side outflow
    both have the sign of x_v; the valve is its own mirror image (swap supply and tank and
    reverse the spool), and more spool raises p1' and lowers p2'."""
    p1, p2 = max(p1, Pr + 1.0), max(p2, Pr + 1.0)
    params = plant(Pr=Pr)
    f = arm_model.make_derivatives(params)
    (_, _, p1_up, p2_up, _), up = f((22.5 * DEG, 0.0, p1, p2, xv), 0.0, 0.0, details=True)
    (_, _, p1_down, p2_down, _), down = f((22.5 * DEG, 0.0, p1, p2, -xv), 0.0, 0.0, details=True)
    assert up["q1"] > 0.0 and up["q2"] > 0.0
    assert down["q1"] < 0.0 and down["q2"] < 0.0
    assert p1_up > p1_down and p2_up < p2_down
    _, mirror1 = f((22.5 * DEG, 0.0, 315e5 + Pr - p1, p2, -xv), 0.0, 0.0, details=True)
    _, mirror2 = f((22.5 * DEG, 0.0, p1, 315e5 + Pr - p2, -xv), 0.0, 0.0, details=True)
    assert mirror1["q1"] == pytest.approx(-up["q1"], rel=1e-9)
    assert mirror2["q2"] == pytest.approx(-up["q2"], rel=1e-9)


def leaking_equilibrium(params, theta):
    """The state and current that hold the arm still at theta against gravity and leakage.

    Force balance: p1 A1 - p2 A2 = C2 cos(theta) / lever. Holding both pressures against the
    leakage Clm (p1 - p2) takes a valve flow q1 = q2 = leak, which with eq. (11) needs
    sqrt(Ps - p1) = sqrt(p2 - Pr) (or sqrt(p1 - Pr) = sqrt(Ps - p2) for x_v < 0): in both
    branches p1 + p2 = Ps + Pr. So p1 = (F + (Ps + Pr) A2) / (A1 + A2), and x_v = leak / (kq g).
    """
    h = by_hand(params, theta, 0.0)
    A1, A2, Ps, Pr = params["A1"], params["A2"], params["Ps"], params["Pr"]
    force = h["C2"] * math.cos(theta) / h["lever"]
    p1 = (force + (Ps + Pr) * A2) / (A1 + A2)
    p2 = Ps + Pr - p1
    leak = params["Clm"] * (p1 - p2)
    g = math.sqrt(p2 - Pr) if leak >= 0.0 else math.sqrt(p1 - Pr)
    xv = leak / (params["kq"] * g)
    return (theta, 0.0, p1, p2, xv), xv / params["K_I"], h


@FAST
@given(theta=st.floats(-20 * DEG, 70 * DEG), M=st.floats(0.0, 600.0), Clm=st.floats(0.0, 1e-10),
       Pr=st.sampled_from([0.0, 2e5]))
def test_state_is_steady_at_the_computed_equilibrium(theta, M, Clm, Pr):
    """Every rate is zero there (payloads up to 600 kg put p1 above p2, so both spool
    directions and both orifice branches occur)."""
    params = plant(M=M, Clm=Clm, Pr=Pr)
    state, i_valve, h = leaking_equilibrium(params, theta)
    rates = arm_model.make_derivatives(params)(state, i_valve, 0.0)
    assert rates[0] == 0.0
    assert rates[1] == pytest.approx(0.0, abs=1e-12 * (1.0 + h["C2"] / h["C1"]))
    leak_rate = params["beta_e"] * Clm * abs(state[2] - state[3]) / min(h["V1"], h["V2"])
    assert rates[2] == pytest.approx(0.0, abs=1e-9 * leak_rate + 1e-6)
    assert rates[3] == pytest.approx(0.0, abs=1e-9 * leak_rate + 1e-6)
    assert rates[4] == pytest.approx(0.0, abs=1e-15)


def test_integrated_equilibrium_with_leakage_stays_still():
    """Integrated for 0.5 s at the nominal leakage, 30 deg: nothing moves; 1 % less current
    and the arm drifts, so the check can fail."""
    params = plant()
    state, i_valve, _ = leaking_equilibrium(params, 30 * DEG)
    assert state[4] < 0.0  # nominal payload: p1 < p2, the spool bleeds chamber 1 to tank
    for current, still in ((i_valve, True), (0.99 * i_valve, False)):
        params.update(theta0=state[0], omega0=0.0, p1_0=state[2], p2_0=state[3], x_spool0=state[4])
        arm = ArmIntegrator(params, rtol=1e-10)
        for _ in range(100):
            arm.advance(0.005, current, 0.0)
        drift = abs(arm.state[0] - state[0])
        assert (drift < 1e-9) if still else (drift > 1e-7), drift


@FAST
@given(theta=st.floats(-20 * DEG, 75 * DEG), omega=speeds, p1=st.floats(0.0, 40e6), p2=st.floats(0.0, 40e6),
       Clm=st.floats(0.0, 1e-10), capacity=st.sampled_from([0.0, 0.02, 1.0]))
def test_oil_volume_balance_with_the_valve_closed(theta, omega, p1, p2, Clm, capacity):
    """Leakage only moves oil from one chamber to the other, and each relief valve takes
    k_relief (p - 346.5e5 Pa) out to tank above its setting (k_relief = capacity * 7.46874e-9
    m3/(s.Pa): 3 kq K_I 200 mA sqrt(Ps) over 10 % of the setting, docs/model.md): sum V p' / beta = -(A1 - A2) v - relief,
    the volume the piston sweeps net of the rod less what the relief valves let out."""
    params = plant(Clm=Clm, relief_capacity=capacity)
    k_relief = capacity * 3.0 * 1.537e-5 * 5e-4 * 200.0 * math.sqrt(315e5) / (0.1 * 346.5e5)
    _, _, p1_dot, p2_dot, _ = arm_model.make_derivatives(params)((theta, omega, p1, p2, 0.0), 0.0, 0.0)
    h = by_hand(params, theta, omega)
    beta = params["beta_e"]
    swept = -(params["A1"] - params["A2"]) * h["v_piston"]
    relief = k_relief * (max(p1 - 346.5e5, 0.0) + max(p2 - 346.5e5, 0.0))
    scale = params["A1"] * abs(h["v_piston"]) + Clm * abs(p1 - p2) + relief
    assert (h["V1"] * p1_dot + h["V2"] * p2_dot) / beta == pytest.approx(swept - relief, abs=1e-12 * scale + 1e-20)
