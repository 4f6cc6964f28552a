"""The plant's Model Exchange FMU over a 10 s run (issue 27, docs/performance.md): the number of
right-hand-side calls (fmi2GetDerivatives) and the wall time, in two hosts.

1. fmpy: `fmpy.simulate_fmu(..., fmi_type='ModelExchange')`, CVode at rtol 1e-8, driven by the
   paper sine's recorded controller current (a co-simulation closed loop of scenarios/sine.toml
   first, its i_valve held over each 5 ms step: a repeated time in fmpy's input is a jump).
2. Our master's closed loop with the same plant (`--plant-interface model-exchange`, CVode at
   1e-8), beside the co-simulation closed loop, both timed in this run.

    python -m bench.model_exchange_run [--fmu-dir fmus] [--stop-time 10] [--tolerance 1e-8]
"""
import argparse
import time
from pathlib import Path

import numpy as np

from bench.provenance import load_average, source_commit

REPO = Path(__file__).resolve().parent.parent
SINE = REPO / "scenarios" / "sine.toml"


def held_input(times, values, name: str, zero=("tau_ext",)) -> np.ndarray:
    """fmpy's input signal for a value held over each step [t_k, t_k+1): each time but the first
    and last twice, the old value then the new (fmpy reads a repeated time as a jump); the inputs
    named in `zero` held at 0."""
    t = np.repeat(times, 2)[1:-1]
    v = np.repeat(values[:-1], 2)
    signal = np.zeros(len(t), dtype=[("time", np.float64), (name, np.float64), *((z, np.float64) for z in zero)])
    signal["time"], signal[name] = t, v
    return signal


def fmpy_run(plant_fmu: Path, current, start_values: dict, stop_time: float, tolerance: float):
    """(result, right-hand-side calls, wall time s) of fmpy's own Model Exchange simulation."""
    from fmpy import extract, instantiate_fmu, read_model_description, simulate_fmu

    md = read_model_description(str(plant_fmu))
    unzipped = extract(str(plant_fmu))
    fmu = instantiate_fmu(unzipped, md, fmi_type="ModelExchange")
    calls = [0]
    get_derivatives = fmu.getDerivatives

    def counted(dx, nx):
        calls[0] += 1
        return get_derivatives(dx, nx)

    fmu.getDerivatives = counted  # fmpy's CVode takes the instance's method when it starts
    started = time.perf_counter()
    result = simulate_fmu(str(plant_fmu), fmi_type="ModelExchange", stop_time=stop_time, relative_tolerance=tolerance,
                          input=current, start_values=start_values, output_interval=0.005, model_description=md,
                          fmu_instance=fmu, record_events=False)
    elapsed = time.perf_counter() - started
    fmu.freeInstance()
    return result, calls[0], elapsed


def main(argv=None) -> int:
    from orchestrator.core.simulation import simulate

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fmu-dir", default=str(REPO / "fmus"))
    parser.add_argument("--stop-time", type=float, default=10.0)
    parser.add_argument("--tolerance", type=float, default=1e-8)
    args = parser.parse_args(argv)
    fmu_dir = Path(args.fmu_dir)
    print(f"commit {source_commit()}, load {load_average():.1f}, {args.stop_time:g} s of scenarios/sine.toml")

    started = time.perf_counter()
    cs = simulate(SINE, fmu_dir=fmu_dir, stop_time=args.stop_time)
    cs_wall = time.perf_counter() - started
    started = time.perf_counter()
    me = simulate(SINE, fmu_dir=fmu_dir, stop_time=args.stop_time, plant_interface="model-exchange",
                  plant_tolerance=args.tolerance)
    me_wall = time.perf_counter() - started
    theta_gap = np.max(np.abs(me.result["plant.theta"] - cs.result["plant.theta"]))
    print(f"our master, closed loop: co-simulation {cs_wall:.2f} s, model-exchange {me_wall:.2f} s "
          f"({me_wall / cs_wall:.2f}x), max |theta_ME - theta_CS| {theta_gap:.3g} rad; the master's CVode: "
          + ", ".join(f"{key} {value}" for key, value in me.plant_integration.items()))

    current = held_input(cs.result["time"], cs.result["controller.i_valve"], "i_valve")
    start_values = {name: cs.parameters["plant"][name] for name in cs.scenario.parameters["plant"]}
    plant_me = fmu_dir / "HydraulicArmME.fmu"
    result, rhs_calls, wall = fmpy_run(plant_me, current, start_values, args.stop_time, args.tolerance)
    at_points = np.interp(cs.result["time"], result["time"], result["theta"])
    print(f"fmpy simulate_fmu ModelExchange, CVode rtol {args.tolerance:g}, the recorded current: "
          f"{rhs_calls} right-hand-side calls, {wall:.2f} s wall, {wall / rhs_calls * 1e6:.1f} us a call all in; "
          f"max |theta - theta_CS| {np.max(np.abs(at_points - cs.result['plant.theta'])):.3g} rad")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
