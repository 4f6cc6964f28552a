"""Tuning and comparison of the SMC and PID laws on the monolithic loop (docs/controller.md).

Regenerates the numbers of docs/controller.md (same equations and timing as the FMUs, no FMI):
    python -m bench.tune_controllers table          # SMC vs PID at their defaults, sine and step, beta_e 15e9 and 1.5e9
    python -m bench.tune_controllers grid           # the envelope: plant M x beta_e (9 points) + b1 x3, both laws
    python -m bench.tune_controllers disturbance    # recovery after the 200 N.m torque step of sine_disturbance
    python -m bench.tune_controllers timing         # predictive vs same_instant, both laws, nominal
    python -m bench.tune_controllers robustness     # SMC with plant/controller mismatch
    python -m bench.tune_controllers reference-tv   # TV/s of the current the reference itself needs
    python -m bench.tune_controllers moves          # users' own moves: the other trajectory shapes, both laws
    python -m bench.tune_controllers smc-envelope   # issue 10's SMC gain search over its stiff-oil grid (history: section 7.5)
    python -m bench.tune_controllers poles          # discrete closed-loop eigenvalues at a hold, over the envelope
    python -m bench.tune_controllers smc-search [beta_e]   # the old nominal SMC grid search
    python -m bench.tune_controllers pid-search [beta_e]   # the PID grid search (predictive timing)
"""
import itertools
import math
import sys
from multiprocessing import Pool

import numpy as np

from bench.monolithic import simulate_monolithic
from plant_fmu import arm_model
from plant_fmu.ode_solvers import rk4
from controller_fmu import sliding_mode_law
from controller_fmu.controller_interface import SampledController
from trajectory_fmu import trajectory_shapes

DEG = math.pi / 180.0
TOL = 0.02 * DEG  # the paper's error band, rad
SCENARIOS = {"sine": (10.0, {"shape": "sine"}), "step": (5.0, {"shape": "step"})}
# w3 = A1 J(22.5 deg) / C1 (nominal), so that k w3 = 1 and (w1, w2) = (2 zeta wn, wn^2): see docs/controller.md.
W3 = 7.6e-6


def smc_gains(wn, zeta, lam, K, phi, **extra):
    return dict(w1=2.0 * zeta * wn, w2=wn * wn, w3=W3, lam=lam, K=K, phi=phi, **extra)


def metrics(r, t_skip=0.5):
    """Metrics of one run: errors in deg, IAE in deg.s, settling time into +-0.02 deg in s,
    total variation of the current per second (whole run and after 2 s) and max |i| in mA."""
    t = r["time"]
    e = r["theta"] - r["theta_ref"]
    Tc = t[1] - t[0]
    outside = np.nonzero(~(np.abs(e) <= TOL))[0]
    if len(outside) == 0:
        settle = 0.0
    elif outside[-1] == len(t) - 1:
        settle = math.inf
    else:
        settle = t[outside[-1] + 1]
    i = r["i_valve"]
    late = t >= 2.0
    return {
        "max_err_after": float(np.max(np.abs(e[t > t_skip])) / DEG),
        "max_err_2s": float(np.max(np.abs(e[late])) / DEG) if late.any() else math.nan,
        "iae": float(np.sum(np.abs(e)) * Tc / DEG),
        "settle": float(settle),
        "tv_per_s": float(np.sum(np.abs(np.diff(i))) / (t[-1] - t[0])),
        "tv_per_s_2s": float(np.sum(np.abs(np.diff(i[late]))) / (t[-1] - 2.0)) if late.sum() > 1 else math.nan,
        "max_i": float(np.max(np.abs(i))),
    }


# The envelope of issue 10: plant payload x plant bulk modulus, plus Coulomb friction x3; the
# controller keeps its nominal model (M 22 kg, beta_e 15e9 Pa).
GRID = tuple({"M": M, "beta_e": beta} for M in (11.0, 22.0, 33.0) for beta in (7.5e9, 15e9, 30e9)) + ({"b1": 6.0},)
DISTURBANCE_START = 5.0  # s, scenarios/sine_disturbance.toml
DISTURBANCE_TORQUE = 200.0  # N.m


def run(shape, law="smc", controller=None, plant=None, Tc=0.005, stop=None, **kw):
    stop_default, traj = SCENARIOS[shape]
    return simulate_monolithic(stop or stop_default, Tc, law=law, plant=plant, controller=controller,
                               trajectory=traj, **kw)


def fmt(m):
    return ("err>0.5s %.4f deg, err>2s %.4f, IAE %.4f deg.s, settle %.3f s, TV %.1f mA/s (after 2 s %.1f), max|i| %.1f mA"
            % (m["max_err_after"], m["max_err_2s"], m["iae"], m["settle"], m["tv_per_s"], m["tv_per_s_2s"], m["max_i"]))


def reference_current(plant=None, shape="sine", t_end=10.0, dt=2e-5, p2_start=None):
    """The valve current (mA) that makes the nominal plant follow the reference exactly.

    Along the reference, the arm equation gives the load pressure p_L(t) (friction included);
    the continuity equations then give the spool position x_v that produces dp_L/dt, and the
    rod-side pressure p2 follows its own continuity equation (integrated here, explicit
    midpoint, from p2_start); the current is I = (x_v + tau_v dx_v/dt) / K_I, valve lag
    included. Returns (t, I) on the grid dt.
    """
    p = arm_model.default_parameters()
    p.update(plant or {})
    traj = trajectory_shapes.default_parameters()
    traj["shape"] = shape
    ref = trajectory_shapes.make_reference(traj)
    C1, C2 = arm_model.inertia_and_gravity(p)
    A1, A2, beta, kq, Clm = p["A1"], p["A2"], p["beta_e"], p["kq"], p["Clm"]
    ratio = A2 / A1
    Ps, Pr = p["Ps"], p["Pr"]
    orifice = arm_model.make_orifice(p)  # the plant's, with its laminar band

    def p_load(t):
        th, om, al, _ = ref(t)
        fr = p["b1"] * math.tanh(om / p["omega_coulomb"]) + p["b2"] * om
        return (C1 * al + C2 * math.cos(th) + fr) / (A1 * arm_model.cylinder_lever(p, th))

    def spool_and_p2dot(t, p2):
        th, om, _, _ = ref(t)
        J = arm_model.cylinder_lever(p, th)
        V1, V2 = arm_model.chamber_volumes(p, arm_model.piston_position(p, th))
        pl = p_load(t)
        pl_dot = (p_load(t + 1e-6) - p_load(t - 1e-6)) / 2e-6
        p1 = pl + ratio * p2
        leak = Clm * (p1 - p2)
        drift = beta / V1 * (-A1 * J * om - leak) - ratio * beta / V2 * (A2 * J * om + leak)
        need = pl_dot - drift  # = beta kq x_v (g1/V1 + ratio g2/V2)
        if need >= 0.0:
            g1, g2 = orifice(Ps - p1), orifice(p2 - Pr)
        else:
            g1, g2 = orifice(p1 - Pr), orifice(Ps - p2)
        xv = need / (beta * kq * (g1 / V1 + ratio * g2 / V2))
        p2dot = beta / V2 * (A2 * J * om - kq * g2 * xv + leak)
        return xv, p2dot

    n = int(round(t_end / dt))
    t = np.arange(n + 1) * dt
    xv = np.empty(n + 1)
    p2 = 150e5 if p2_start is None else p2_start
    for k in range(n + 1):
        xv[k], d1 = spool_and_p2dot(t[k], p2)
        if k < n:
            _, d2 = spool_and_p2dot(t[k] + 0.5 * dt, p2 + 0.5 * dt * d1)
            p2 += dt * d2
    current = (xv + p["tau_v"] * np.gradient(xv, dt)) / p["K_I"]
    return t, current


def reference_tv(plant=None, t_from=0.5, t_end=10.0, sample=0.005):
    """TV/s of the reference current sampled every `sample` s over [t_from, t_end]."""
    t, i = reference_current(plant, t_end=t_end)
    step = int(round(sample / (t[1] - t[0])))
    ts, js = t[::step], i[::step]
    keep = ts >= t_from
    return float(np.sum(np.abs(np.diff(js[keep]))) / (t_end - t_from)), float(np.max(np.abs(js[keep])))


def _job(args):
    law, controller, plant, shapes = args
    return [metrics(run(sh, law=law, controller=controller, plant=plant)) for sh in shapes]


def search(law, grid, plant, shapes=("sine", "step")):
    with Pool() as pool:
        results = pool.map(_job, [(law, g, plant, shapes) for g in grid])
    return list(zip(grid, results))


def smc_search(beta):
    grid = [smc_gains(wn, z, lam, K, K / kb, beta_e=beta)
            for wn, z, lam, K, kb in itertools.product((20, 25, 30), (0.9, 1.0, 1.2), (100, 200, 300, 400), (1e4, 3e4), (50, 100, 200))]
    rows = search("smc", grid, {"beta_e": beta})
    # Rank by the worse of the two errors after 0.5 s; chattering runs (TV > 100 mA/s) excluded.
    rows = [r for r in rows if all(m["tv_per_s"] < 100 and m["max_i"] < 200 for m in r[1])]
    rows.sort(key=lambda r: max(m["max_err_after"] for m in r[1]))
    for g, (ms, mt) in rows[:15]:
        print({k: g[k] for k in ("w1", "w2", "lam", "K", "phi")}, "| sine", fmt(ms), "| step", fmt(mt))


def pid_search(beta):
    # The soft oil (1.5e9) has a hydraulic mode 3x slower: a lower range of Kp, and Kd up to 5.
    kps, ratios, kds = ((300, 450, 600, 700), (4, 8, 12, 16, 24), (0, 2)) if beta > 5e9 else \
        ((60, 90, 120, 180, 240, 300), (2, 4, 6, 10), (0, 2, 5))
    grid = [dict(Kp=kp, Ki=kp * ri, Kd=kd, tau_d=0.01)
            for kp, ri, kd in itertools.product(kps, ratios, kds)]
    rows = search("pid", grid, {"beta_e": beta})
    # Feasible: no saturation, no chattering (TV < 100 mA/s), settles on the step (stable).
    rows = [r for r in rows if all(m["max_i"] < 199.0 and m["tv_per_s"] < 100 for m in r[1]) and math.isfinite(r[1][1]["settle"])]
    rows.sort(key=lambda r: r[1][0]["iae"] + r[1][1]["iae"])  # total IAE of sine and step
    for g, (ms, mt) in rows[:10]:
        print(g, "| sine", fmt(ms), "| step", fmt(mt))


def table():
    print("| law | beta_e | scenario | max err after 0.5 s (deg) | max err after 2 s (deg) | IAE (deg.s) | settling into 0.02 deg (s) | TV of i (mA/s) | max abs(i) (mA) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for beta in (15e9, 1.5e9):
        for law in ("smc", "pid"):
            for shape in ("sine", "step"):
                m = metrics(run(shape, law=law, plant={"beta_e": beta}))
                print("| %s | %.3g | %s | %.4f | %.4f | %.4f | %.3f | %.1f | %.1f |" % (
                    law.upper(), beta, shape, m["max_err_after"], m["max_err_2s"], m["iae"], m["settle"], m["tv_per_s"], m["max_i"]))


# Users' own moves (docs/controller.md section 9): (label, trajectory overrides, stop time s, the
# time from which the first error column counts, s); the nominal plant starts at 15 deg.
MOVES = (
    ("quintic 15 -> 30 deg in 1 s", {"shape": "quintic", "duration": 1.0}, 4.0, 0.5),
    ("septic 15 -> 35 deg in 0.5 s", {"shape": "septic", "theta_end": 35.0 * DEG, "duration": 0.5}, 4.0, 0.5),
    ("ramps 15 -> 30 -> 20 deg (corners at 0.5, 1.5, 2.5 s)", {"shape": "ramps", "ramp_times": "0,0.5,1.5,2.5", "ramp_angles": "15,15,30,20"}, 4.0, 0.5),
    ("sine 7.5 deg at 1 Hz", {"shape": "sine", "frequency": 1.0}, 4.0, 0.5),
    ("sine 5 deg at 2 Hz", {"shape": "sine", "amplitude": 5.0 * DEG, "frequency": 2.0}, 4.0, 0.5),
    ("step 15 -> 30 deg at 1 s", {"shape": "step", "t_start": 1.0}, 3.0, 1.5),
)


def _after(r, t_from):
    keep = r["time"] > t_from
    return float(np.max(np.abs(r["theta"] - r["theta_ref"])[keep]) / DEG)


def moves_table():
    print("| move | SMC after the first time | SMC after 1 s more | PID after the first time | SMC max abs(i) (mA) | SMC lowest chamber pressure (bar) |")
    print("|---|---|---|---|---|---|")
    for label, traj, stop, t_from in MOVES:
        smc = simulate_monolithic(stop, 0.005, law="smc", trajectory=traj)
        pid = simulate_monolithic(stop, 0.005, law="pid", trajectory=traj)
        print("| %s (from %.1f s) | %.4f | %.4f | %.3f | %.1f | %.1f |" % (
            label, t_from, _after(smc, t_from), _after(smc, t_from + 1.0), _after(pid, t_from),
            float(np.max(np.abs(smc["i_valve"]))), float(min(smc["p1"].min(), smc["p2"].min())) / 1e5))


def grid_errors(law="smc", controller=None, timing="predictive", shapes=("sine", "step")):
    """[(plant overrides, {shape: max error after 0.5 s in deg})] over GRID."""
    return [(plant, {sh: metrics(run(sh, law=law, controller=controller, plant=plant, timing=timing))["max_err_after"]
                     for sh in shapes}) for plant in GRID]


def disturbance_recovery(law="smc", controller=None, timing="predictive", after=0.5):
    """Max error (deg) from DISTURBANCE_START + after to the end of the sine with the torque step,
    and the peak error after the step."""
    r = run("sine", law=law, controller=controller, timing=timing,
            tau_ext=lambda t: DISTURBANCE_TORQUE if t >= DISTURBANCE_START else 0.0)
    e = np.abs(r["theta"] - r["theta_ref"]) / DEG
    return float(np.max(e[r["time"] >= DISTURBANCE_START + after])), float(np.max(e[r["time"] >= DISTURBANCE_START]))


def grid_table():
    print("| plant | SMC sine | PID sine | SMC step | PID step |")
    print("|---|---|---|---|---|")
    smc, pid = grid_errors("smc"), grid_errors("pid")
    for (plant, s), (_, p) in zip(smc, pid):
        name = ", ".join("%s %.3g" % kv for kv in plant.items())
        print("| %s | %.4f | %.4f | %.4f | %.4f |" % (name, s["sine"], p["sine"], s["step"], p["step"]))


def _envelope_job(c):
    errors = [[e["sine"], e["step"]] for _, e in grid_errors("smc", c)]
    return c, errors, disturbance_recovery("smc", c)[0], metrics(run("sine", controller=c))["tv_per_s"]


def smc_envelope_search():
    """Rank SMC gains by the worst max error after 0.5 s over GRID (both scenarios, the M 11 kg /
    beta_e 30e9 corner included), with the acceleration model and the start-up blend of section 7."""
    grid = [dict(w1=2 * wn, w2=wn * wn, w3=W3 * w3_factor, lam=lam, phi=phi, K=1e4, tau_obs=tau_obs, t_blend=0.25,
                 accel_model="reference")
            for wn, w3_factor, lam, phi, tau_obs in itertools.product((35, 40, 45), (0.25, 0.3, 0.35, 0.5), (125, 150), (100, 150), (0.03, 0.05))]
    with Pool(2) as pool:
        rows = pool.map(_envelope_job, grid, chunksize=4)
    corner = GRID.index({"M": 11.0, "beta_e": 30e9})

    def worst(errors):
        return max(max(e) for e in errors)

    rows.sort(key=lambda r: worst(r[1]))
    for c, errors, recovery, tv in rows[:20]:
        print({k: c[k] for k in ("w1", "w2", "w3", "lam", "phi", "tau_obs")},
              "worst %.4f | corner %.4f/%.4f | nominal %.4f/%.4f | recovery %.4f | TV %.1f" % (
                  worst(errors), errors[corner][0], errors[corner][1], errors[4][0], errors[4][1], recovery, tv))


def closed_loop_map(plant=None, controller=None, Tc=0.005, substeps=20):
    """F(z, ref) -> z one period later for the SMC loop: z = plant state + the controller's state
    (SampledController.state); the plant by RK4 with `substeps` steps (a fixed map, unlike the
    adaptive DOPRI5), the reference held at ref."""
    plant_params = arm_model.default_parameters()
    plant_params.update(plant or {})
    law_params = sliding_mode_law.default_parameters()
    law_params.update(controller or {})
    derivatives = arm_model.make_derivatives(plant_params)
    ctrl = SampledController(sliding_mode_law.SlidingModeController(law_params, Tc), 200.0, "measured", "predictive")

    def clamp(state):
        return arm_model.clamp_to_floor(plant_params, state)

    def step(z, ref):
        x = tuple(z[:5])
        ctrl.state = tuple(z[5:])
        i, _ = ctrl.command(ref, *x[:4])
        ctrl.advance(ref, *x[:4])
        x = rk4(derivatives, x, Tc, substeps, post_step=clamp, args=(i, 0.0))
        return np.array(tuple(x) + tuple(ctrl.state))

    z0 = np.array(tuple(arm_model.initial_state(plant_params)) + tuple(ctrl.state))
    return step, z0


def hold_poles(plant=None, controller=None, theta_deg=30.0, periods=1000, newton=8):
    """Eigenvalues of the linearised one-period map of the SMC loop at the hold theta_deg (the
    step's end): run from the paper's initial state for `periods` periods, refine the fixed point
    by Newton (least squares: the loop has neutral directions, eigenvalue 1), then central
    differences. Returns (eigenvalues other than 1, largest modulus first; the peak-to-peak angle
    in rad over the last 50 periods of the run: above ~1e-7 rad the loop is in a limit cycle and
    there is no hold to linearise about)."""
    step, z = closed_loop_map(plant, controller)
    ref = (theta_deg * DEG, 0.0, 0.0, 0.0)
    good = np.isfinite(z)
    z = np.where(good, z, 0.0)
    thetas = []
    for _ in range(periods):
        z = step(z, ref)
        thetas.append(z[0])
    wobble = float(np.ptp(thetas[-50:]))
    scale = np.maximum(np.abs(z), 1e-6)

    def jacobian(z):
        f0, columns = step(z, ref), []
        for j in range(len(z)):
            dz = np.zeros(len(z))
            dz[j] = 1e-6 * scale[j]
            columns.append((step(z + dz, ref) - step(z - dz, ref)) / (2e-6 * scale[j]))
        return f0, np.array(columns).T

    for _ in range(newton):
        f0, jac = jacobian(z)
        residual = f0 - z
        if np.max(np.abs(residual) / scale) < 1e-9:
            break
        z = z + np.linalg.lstsq((jac - np.eye(len(z))) / scale, -residual, rcond=1e-10)[0] / scale
    f0, jac = jacobian(z)
    eigenvalues = sorted(np.linalg.eigvals(jac), key=lambda e: -abs(e))
    return [e for e in eigenvalues if abs(e - 1.0) > 1e-4], wobble


def poles_table(controller=None):
    """At the 30 deg hold: the largest eigenvalue modulus, and the largest of the fast modes (angle
    above pi/2 per period: the hydraulic mode, near the Nyquist frequency). A loop that does not
    settle to a hold (a limit cycle) is reported as such."""
    print("| plant | largest abs(z) | fastest mode z | its abs(z) |")
    print("|---|---|---|---|")
    for plant in GRID[:9]:
        eigenvalues, wobble = hold_poles(plant, controller)
        name = "M %g, beta_e %.3g" % (plant["M"], plant["beta_e"])
        if wobble > 1e-7:
            print("| %s | limit cycle (%.2g deg peak to peak at the hold) | | |" % (name, wobble / DEG))
            continue
        fast = max((e for e in eigenvalues if abs(np.angle(e)) > math.pi / 2), key=abs, default=complex("nan"))
        print("| %s | %.3f | %.3f%+.3fj | %.3f |" % (name, abs(eigenvalues[0]), fast.real, abs(fast.imag), abs(fast)))


ROBUSTNESS = {
    "nominal (15e9)": ({}, {}),
    "beta_e 1.5e9, controller at its defaults (it estimates the oil)": ({"beta_e": 1.5e9}, {}),
    "beta_e 1.5e9, controller told 1.5e9": ({"beta_e": 1.5e9}, {"beta_e": 1.5e9}),
    "plant M +50%": ({"M": 33.0}, {}),
    "plant beta_e -30%": ({"beta_e": 10.5e9}, {}),
    "plant b1, b2 x3": ({"b1": 6.0, "b2": 9.0}, {}),
}


def robustness():
    for name, (plant, controller) in ROBUSTNESS.items():
        for shape in ("sine", "step"):
            print(name, shape, fmt(metrics(run(shape, plant=plant, controller=controller))))


if __name__ == "__main__":
    cmd = sys.argv[1] if len(sys.argv) > 1 else "table"
    beta_arg = float(sys.argv[2]) if len(sys.argv) > 2 else 15e9
    if cmd == "table":
        table()
    elif cmd == "grid":
        grid_table()
    elif cmd == "disturbance":
        for law in ("smc", "pid"):
            print(law, "max error from 0.5 s after the step on: %.4f deg, peak after the step: %.4f deg" % disturbance_recovery(law))
    elif cmd == "timing":
        for law in ("smc", "pid"):
            for timing in ("predictive", "same_instant"):
                for shape in ("sine", "step"):
                    print(law, timing, shape, fmt(metrics(run(shape, law=law, timing=timing))))
    elif cmd == "smc-envelope":
        smc_envelope_search()
    elif cmd == "poles":
        poles_table()
        print("with accel_model = pressure (the paper's acceleration in the equivalent control):")
        poles_table({"accel_model": "pressure"})
    elif cmd == "robustness":
        robustness()
    elif cmd == "reference-tv":
        for beta in (15e9, 1.5e9):
            tv, imax = reference_tv({"beta_e": beta})
            print("beta_e %.3g: reference current TV %.2f mA/s over [0.5, 10] s, max |i| %.1f mA" % (beta, tv, imax))
    elif cmd == "moves":
        moves_table()
    elif cmd == "smc-search":
        smc_search(beta_arg)
    elif cmd == "pid-search":
        pid_search(beta_arg)
    else:
        raise SystemExit(__doc__)
