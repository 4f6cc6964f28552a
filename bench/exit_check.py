"""Does a Python process that ran our FMUs end cleanly? (PythonFMU issue #228, docs/interop.md)

    python -m bench.exit_check [--runs 300] [--cycles 30] [--fmus DIR]

Each run is a fresh interpreter doing what a user's script does, then exiting normally (no
os._exit): every FMU of DIR through fmpy, `cycles` times (load, instantiate, initialize, 20
steps, terminate, free), then, every other run, a closed-loop `simulate()` of the sine scenario
(0.1 s) with those FMUs. Prints how many runs ended with a non-zero status or a signal.
Why cycles: pythonfmu 0.7.0's library drops a reference it does not own (the slave module's
dict) at every fmi2Instantiate, so the damage grows with the number of instances a process
made; the test session and the benchmark make dozens, and aborted at exit now and then
("corrupted double-linked list", PythonFMU issue #228).
"""
import argparse
import collections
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
    for cycle in range(int(sys.argv[3])):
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
    parser.add_argument("--cycles", type=int, default=30, help="instances of each FMU per run, one after the other")
    parser.add_argument("--fmus", type=Path, default=REPO / "fmus")
    parser.add_argument("--parallel", type=int, default=2)
    args = parser.parse_args(argv)
    outcomes = collections.Counter()
    failures = []
    running = []
    started = 0
    while started < args.runs or running:
        while started < args.runs and len(running) < args.parallel:
            cmd = [sys.executable, "-c", RUN, str(args.fmus.resolve()), str(started % 2), str(args.cycles)]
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
    print(f"{args.runs} runs of {args.cycles} cycles with the FMUs of {args.fmus}: " + ", ".join(f"{n} {what}" for what, n in outcomes.most_common()))
    for what, line in failures[:10]:
        print(f"  {what}: {line}")
    return 0 if outcomes["clean exit"] == args.runs else 1


if __name__ == "__main__":
    sys.exit(main())
