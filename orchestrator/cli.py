"""The `hydroarm` command line: build, simulate, compare, validate, info (and more, see --help).

Errors are printed in plain words with a non-zero exit status and no traceback.
"""
import argparse
import logging
import sys
from pathlib import Path

from orchestrator.core.scenario import ALGORITHMS, ScenarioError
from orchestrator.core.simulation import RunError, SystemConfigError
from orchestrator.options import CliError, parse_sets

EXIT_USAGE = 2
EXIT_FAILED = 1
EXIT_INTERRUPTED = 130  # 128 + SIGINT, as a shell reports a command ended by Ctrl-C


def _fmus_arg(args) -> dict:
    return {"controller": getattr(args, "controller", None), "plant": getattr(args, "plant", None),
            "trajectory": getattr(args, "trajectory_fmu", None)}


def cmd_build(args):
    from fmu_build.builder import build_all

    for path in build_all(Path(args.out)):
        print(f"built {path}")


def _run_and_write(scenario, args, fmus, out_dir):
    """The run streams its rows into the run folder's staging folder as it goes, and no Ctrl-C
    after its last step loses it (results.run_into_folder); its metrics are computed from every
    step on the way (running_metrics.py)."""
    from orchestrator.core.progress import ProgressBar
    from orchestrator.core.results import run_into_folder

    return run_into_folder(scenario, out_dir, fmus=fmus, overrides=parse_sets(args.set), algorithm=args.algorithm,
                           stop_time=args.stop_time, fmu_dir=args.fmu_dir, progress=ProgressBar(f"{Path(str(scenario)).stem}"),
                           output_interval=args.output_interval, plant_interface=args.plant_interface,
                           plant_tolerance=args.plant_tolerance)


def cmd_simulate(args):
    scenario = args.scenario
    out = Path(args.out) if args.out else Path("runs") / Path(scenario).stem
    run, metrics, folder = _run_and_write(scenario, args, _fmus_arg(args), out)
    print(f"run folder: {folder}")
    for key in ("max_abs_error_deg", "max_abs_error_after_settle_deg", "rms_error_deg", "settling_time_s",
                "overshoot_deg", "max_abs_current", "current_total_variation_per_s", "min_pressure_pa",
                "max_pressure_pa", "cavitation_time_s", "relief_time_s"):
        if key in metrics:
            print(f"  {key:34s} {metrics[key]}")
    if run.interrupted:  # Ctrl-C: main() says where the run stopped and exits 130
        raise KeyboardInterrupt(f"{run.message} (results up to that point are in {folder}, marked INCOMPLETE)")
    if not run.complete:
        raise CliError(f"{run.message} (results up to that point are in {folder}, marked INCOMPLETE)")


def cmd_compare(args):
    from orchestrator.campaigns.compare import compare

    table = compare(args.scenarios, args.controller, out_dir=Path(args.out), overrides=parse_sets(args.set),
                    algorithm=args.algorithm, stop_time=args.stop_time, fmu_dir=args.fmu_dir, plant=args.plant)
    print(table)
    print(f"comparison written to {args.out}")


def cmd_validate(args):
    from orchestrator.exchange.validation import validate_fmu

    bad = 0
    for path in args.fmus:
        problems = validate_fmu(path)
        if problems:
            bad += 1
            print(f"{path}: {len(problems)} problem(s)")
            for problem in problems:
                print(f"  - {problem}")
        else:
            print(f"{path}: no problems found")
    if bad:
        raise CliError(f"{bad} of {len(args.fmus)} FMU(s) failed validation")


def cmd_info(args):
    from fmpy.util import fmu_info

    path = Path(args.fmu)
    if not path.is_file():
        raise CliError(f"FMU not found: {path}")
    try:
        text = fmu_info(str(path), causalities=["input", "output", "parameter"])
    except Exception as error:  # fmpy raises plain exceptions for unreadable archives
        raise CliError(f"{path}: not a readable FMU ({error})") from None
    print(text)  # outside the try: a closed pipe (`| head`) is not the FMU's fault


def _lazy(module: str, function: str):
    """Import a command's module only when it runs (keeps `hydroarm --help` fast)."""
    import importlib

    return getattr(importlib.import_module(module), function)


def cmd_build_controller(args):
    from fmu_build.user_controller import ControllerBuildError, build_controller

    try:
        path = build_controller(args.law, args.out, args.fmi_version, [Path(p) for p in args.path or []])
    except ControllerBuildError as error:
        raise CliError(str(error)) from None
    print(f"built {path}")


def add_build_controller_command(sub) -> None:
    """`hydroarm build-controller`: a controller FMU from a user's own law (fmu_build/user_controller.py)."""
    p = sub.add_parser("build-controller", help="build a controller FMU from your own control law",
                       description="Check a control-law class of the controller interface (docs/controller-interface.md) "
                                   "and build its controller FMU, with the law's module (and the modules of its "
                                   "package that it imports) packed inside.")
    p.add_argument("law", metavar="MODULE:CLASS", help="the law's class: a module on --path (e.g. my_controller:ProportionalLaw) "
                                                       "or a file (path/to/my_controller.py:ProportionalLaw)")
    p.add_argument("--out", required=True, help="output .fmu file; its name is the FMU's model identifier (e.g. MyController.fmu)")
    p.add_argument("--fmi-version", choices=("2", "3"), default="2", help="FMI version of the FMU (default: 2)")
    p.add_argument("--path", action="append", metavar="FOLDER", help="folder to find MODULE in (default: the current folder); repeatable")
    p.set_defaults(func=cmd_build_controller)


def sweep_design_options(p) -> None:
    """The sweep's random parameters and how their --samples points are placed (sampling.py)."""
    from orchestrator.campaigns.sampling import DESIGNS

    p.add_argument("--vary", action="append", metavar="COMPONENT.NAME=DIST(A,B)",
                   help="random parameter: uniform(lo,hi), normal(mean,std) or loguniform(lo,hi) (lo > 0; "
                        "uniform in log, e.g. plant.beta_e=loguniform(1e9,3e10)); a plain number is in the variable's declared unit "
                        "(mA for a current: controller.i_max=uniform(30,50)), or give a unit: loguniform(1GPa,30GPa); repeatable")
    p.add_argument("--design", choices=DESIGNS, default="mc",
                   help="how the --samples points are placed: mc (independent draws, default), lhs (Latin hypercube: "
                        "one sample per 1/N stratum of every --vary law) or sobol (scrambled Sobol; --samples a power "
                        "of 2); seeded by --seed")


def plant_interface_options(p, exported: bool = False) -> None:
    """--plant-interface and --plant-tolerance (core/model_exchange.py); an export refuses
    model-exchange (exchange/ssp.py, exchange/container.py)."""
    from orchestrator.core.model_exchange import DEFAULT_RELATIVE_TOLERANCE
    from orchestrator.core.system import INTERFACES

    p.add_argument("--plant-interface", choices=INTERFACES,
                   help="the plant FMU's FMI interface the master runs (default: co-simulation); model-exchange: the "
                        "master integrates the plant between communication points with CVode (default plant: "
                        "HydraulicArmME.fmu in the FMU folder)"
                        + (" (refused here: the export carries co-simulation FMUs only)" if exported else ""))
    if not exported:
        p.add_argument("--plant-tolerance", type=float, metavar="RTOL",
                       help="with --plant-interface model-exchange: CVode's relative tolerance (default "
                            f"{DEFAULT_RELATIVE_TOLERANCE:g}; each state's absolute tolerance is its nominal times RTOL)")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="hydroarm", description="Co-simulation of an electro-hydraulic single-arm robot and its controllers (FMI 2.0 and 3.0).")
    parser.add_argument("-v", "--verbose", action="store_true", help="show FMU log messages (info level)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    p = sub.add_parser("build", help="build every FMU", description="Build HydraulicArm, SlidingModeController, PIDController and Trajectory FMUs.")
    p.add_argument("--out", default="fmus", help="output folder (default: fmus)")
    p.set_defaults(func=cmd_build)

    add_build_controller_command(sub)

    def run_options(p):
        p.add_argument("--plant", help="plant FMU (default: HydraulicArm.fmu in the FMU folder)")
        p.add_argument("--set", action="append", metavar="COMPONENT.NAME=VALUE", help="override a parameter; repeatable. A plain number is in the unit the variable "
                       "declares (hydroarm info FMU lists them: currents and PID gains in mA, mA/rad; pressures in Pa), "
                       "or give a unit: 40mA, 0.04A, 22kg, 315bar, 1.5GPa, 20deg")
        p.add_argument("--algorithm", choices=ALGORITHMS, help="master algorithm (default: the scenario's, else gauss-seidel)")
        p.add_argument("--stop-time", type=float, help="stop time in s (default: the scenario's)")
        p.add_argument("--fmu-dir", help="folder with the default FMUs (default: ./fmus or $HYDROARM_FMU_DIR)")

    p = sub.add_parser("simulate", help="run one scenario", description="Run one scenario and write its run folder (results.csv, metrics.json, manifest.json, plots).")
    p.add_argument("scenario", help="scenario TOML file")
    p.add_argument("--controller", help="controller FMU (default: SlidingModeController.fmu)")
    p.add_argument("--trajectory-fmu", help="trajectory FMU (default: Trajectory.fmu)")
    run_options(p)
    p.add_argument("--output-interval", type=float, metavar="SECONDS",
                   help="keep a row of results.csv every SECONDS, a multiple of the step (default: the scenario's, "
                        "else every step); the metrics are computed from every step")
    plant_interface_options(p)
    p.add_argument("--out", help="run folder (default: runs/<scenario name>)")
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser("compare", help="run several controllers on scenarios and tabulate", description="Run every controller FMU on every scenario; print and write a table (markdown, CSV) and overlaid plots.")
    p.add_argument("scenarios", nargs="+", help="scenario TOML files")
    p.add_argument("--controller", action="append", required=True, help="controller FMU; give two or more")
    run_options(p)
    p.add_argument("--out", default="runs/compare", help="output folder (default: runs/compare)")
    p.set_defaults(func=cmd_compare)

    p = sub.add_parser("sweep", help="Monte Carlo / grid campaign on Dask", description="Run a campaign of samples (Monte Carlo and/or full-factorial grid) for one or more controllers on dask.distributed; writes samples.csv, summary tables, plots and a manifest.")
    p.add_argument("scenario", help="scenario TOML file")
    p.add_argument("--controller", action="append", required=True, help="controller FMU; repeatable (every controller sees the same samples)")
    p.add_argument("--samples", type=int, default=0, help="number of Monte Carlo samples (default 0: grid only)")
    sweep_design_options(p)
    p.add_argument("--grid", action="append", metavar="COMPONENT.NAME=V1,V2,...",
                   help="grid parameter values, plain (in the declared unit) or with a unit (plant.M=22kg,30kg); "
                        "each value once, also once converted; repeatable (full factorial)")
    p.add_argument("--seed", type=int, default=0, help="random seed (same seed, same samples and metrics)")
    p.add_argument("--scheduler", help="address of an existing Dask scheduler, tls://HOST:PORT (or tcp:// on this machine: plain tcp lets anyone in; default: a LocalCluster, one worker process per core)")
    p.add_argument("--workers", type=int, help="LocalCluster worker processes (default: one per core)")
    for option, what in (("--tls-ca-file", "the CA that signed the cluster's certificates"),
                         ("--tls-cert", "the client's certificate"), ("--tls-key", "the client's private key")):
        p.add_argument(option, metavar="PEM", help=f"with --scheduler tls://...: {what} (default: Dask's configuration, "
                                                   "distributed.comm.tls.*; see docs/campaigns.md)")
    run_options(p)
    p.add_argument("--out", default="runs/sweep", help="output folder (default: runs/sweep)")
    p.set_defaults(func=lambda args: _lazy("orchestrator.campaigns.campaign", "run_sweep_command")(args))

    exports = (
        ("export-ssp", "write the closed loop as an SSP 1.0 package",
         "Write an SSP 1.0 package (.ssp) of the closed loop: the three FMUs, connections and the scenario's parameter values.",
         "output .ssp file", "orchestrator.exchange.ssp", "export_ssp_command"),
        ("export-fmu", "write the closed loop as one FMU",
         "Write a single co-simulation FMU (container) of trajectory, controller and plant with the scenario's values.",
         "output .fmu file", "orchestrator.exchange.container", "export_fmu_command"),
    )
    for name, summary, description, out_help, module, function in exports:
        p = sub.add_parser(name, help=summary, description=description)
        p.add_argument("scenario", help="scenario TOML file")
        p.add_argument("--controller", help="controller FMU (default: SlidingModeController.fmu)")
        p.add_argument("--trajectory-fmu", help="trajectory FMU (default: Trajectory.fmu)")
        run_options(p)
        plant_interface_options(p, exported=True)
        p.add_argument("--out", required=True, help=out_help)
        p.set_defaults(func=lambda args, module=module, function=function: _lazy(module, function)(args))

    p = sub.add_parser("validate", help="validate FMUs", description="fmpy's validation plus hydroarm's own checks (units, ModelStructure, a short simulation).")
    p.add_argument("fmus", nargs="+", help="FMU files")
    p.set_defaults(func=cmd_validate)

    p = sub.add_parser("info", help="show an FMU's variables", description="Show an FMU's model information and variables, like 'fmpy info'.")
    p.add_argument("fmu", help="FMU file")
    p.set_defaults(func=cmd_info)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING, format="%(name)s: %(message)s")
    try:
        args.func(args)
    except (CliError, ScenarioError, SystemConfigError, RunError) as error:
        print(f"hydroarm {args.command}: error: {error}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt as interrupt:
        if sys.stderr.isatty():
            print(file=sys.stderr)  # end the progress bar's line (and the terminal's ^C)
        print(f"hydroarm {args.command}: {str(interrupt) or 'interrupted'}", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:  # the reader went away (`hydroarm info F | head`): nothing to say to it
        _silence_stdout()
        return EXIT_FAILED
    return 0


def _silence_stdout() -> None:
    """Point stdout at /dev/null so that the interpreter's flush at exit does not fail on the
    closed pipe again (the Python documentation's recipe for SIGPIPE)."""
    import os
    try:
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):  # a stdout without a descriptor (captured): nothing to flush
        pass


def console_main() -> None:
    """Entry point of the `hydroarm` console script."""
    sys.exit(main())


if __name__ == "__main__":
    console_main()
