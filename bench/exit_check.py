"""Does a Python process that ran our FMUs end cleanly? (PythonFMU issue #228, docs/interop.md)

    python -m bench.exit_check [--runs 300] [--fmus DIR]

Each run is a fresh interpreter doing what a user's script does, then exiting normally (no
os._exit): every FMU of DIR through fmpy (load, instantiate, initialize, 20 steps, terminate,
free), then, every other run, a closed-loop `simulate()` of the sine scenario (0.1 s) with
those FMUs. Prints how many runs ended with a non-zero status or a signal (pythonfmu 0.7.0's
library aborted about 1 exit in 20 with "corrupted double-linked list").
"""
import argparse
import collections
import os
import subprocess
import sys
import textwrap
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent

RUN = textwrap.dedent("""
    import sys
    from pathlib import Path
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    fmus = sorted(Path(sys.argv[1]).glob("*.fmu"))
    for path in fmus:
        md = read_model_description(str(path))
        unzipdir = extract(str(path))
        slave = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier=md.coSimulation.modelIdentifier,
                          instanceName=path.stem)
        slave.instantiate()
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        for k in range(20):
            slave.doStep(currentCommunicationPoint=k * 0.005, communicationStepSize=0.005)
        slave.terminate()
        slave.freeInstance()
    if sys.argv[2] == "1":
        from orchestrator.core.simulation import simulate
        run = simulate("scenarios/sine.toml", stop_time=0.1, fmu_dir=Path(sys.argv[1]))
        assert run.complete, run.message
    print("ok")
""")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=300)
    parser.add_argument("--fmus", type=Path, default=REPO / "fmus")
    parser.add_argument("--parallel", type=int, default=2)
    args = parser.parse_args(argv)
    outcomes = collections.Counter()
    failures = []
    running = []
    started = 0
    while started < args.runs or running:
        while started < args.runs and len(running) < args.parallel:
            cmd = [sys.executable, "-c", RUN, str(args.fmus.resolve()), str(started % 2)]
            running.append(subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True))
            started += 1
        proc = running.pop(0)
        out, err = proc.communicate(timeout=300)
        if proc.returncode == 0 and out.strip().endswith("ok"):
            outcomes["clean exit"] += 1
        else:
            what = f"signal {-proc.returncode}" if proc.returncode < 0 else f"exit status {proc.returncode}"
            outcomes[what] += 1
            failures.append((what, (err.strip().splitlines() or ["(no stderr)"])[-1][:200]))
    print(f"{args.runs} runs with the FMUs of {args.fmus}: " + ", ".join(f"{n} {what}" for what, n in outcomes.most_common()))
    for what, line in failures[:10]:
        print(f"  {what}: {line}")
    return 0 if outcomes["clean exit"] == args.runs else 1


if __name__ == "__main__":
    sys.exit(main())
