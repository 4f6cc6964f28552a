"""The FMUs on a machine that does not have the interpreter that built them (issue 11).

A mount namespace (`unshare -m`, we are root) plays the foreign machine: the building
interpreter's installation (sys.base_prefix, hence also the venv's python) and every system
libpython of the same minor version (Debian's libpython3.11) are covered by bind mounts, and
each of the four FMUs is run in our C host (tests/data/fmi2_host.c, dlopen RTLD_LOCAL, no
LD_PRELOAD) with another CPython first on PATH, then with HYDROARM_PYTHON naming a third.
Their outputs must equal what fmpy computes at home. fmpy itself then runs the FMUs in-process
under two other CPython versions (a cached venv each). And with no usable Python at all,
fmi2Instantiate must give fmi2Error and NULL with a log naming every candidate, not a crash.
"""
from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import sysconfig
from importlib import metadata
from pathlib import Path

import pytest

from fmu_build.native_shim import (
    NATIVE_DIR,
    PYTHON_RUNTIME_SOURCES,
    building_interpreter_defines,
    c_compiler_env,
    find_c_compiler,
    find_libpython,
)
from test_native_shim import DATA, _extract, _parse_host

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="mount namespaces and the shim are Linux-only")

SUPPORTED_MINORS = range(10, 14)  # python_runtime.c: 3.10 .. 3.13
BUILD_MINOR = sys.version_info[1]

# Per FMU: the parameter the host sets as k, the input (or second parameter) it sets as u, the
# output it reads as y, and the run. Values keep every output away from saturation and clamps,
# so a wrong computation would show in y.
RUNS = {
    "HydraulicArm": dict(k=("M", 30.0), u=("i_valve", 5.0), y="theta", nsteps=40, dt=0.005),
    "SlidingModeController": dict(k=("K", 8000.0), u=("theta", 0.001), y="i_valve", nsteps=20, dt=0.005),
    "PIDController": dict(k=("Kp", 500.0), u=("theta", 0.001), y="i_valve", nsteps=20, dt=0.005),
    "Trajectory": dict(k=("amplitude", 0.2), u=("frequency", 0.5), y="theta_ref", nsteps=40, dt=0.005),
}
# The C host advances time by t += dt, fmpy by i*dt: the plant's adaptive integrator then sees
# last-bit different communication times (measured: 2.3e-15 relative on theta after 40 steps;
# the controllers and the trajectory agree exactly, under every CPython version tried).
HOST_VS_FMPY_REL = 1e-13

_PROBE = ("import sys, sysconfig, json; v = sysconfig.get_config_var; print(json.dumps(dict("
          "minor=sys.version_info[1], major=sys.version_info[0], impl=sys.implementation.name, base_prefix=sys.base_prefix, "
          "libdir=v('LIBDIR') or '', soname=v('INSTSONAME') or '', multiarch=v('MULTIARCH') or '')))")


# --------------------------------------------------------------------------- the other CPythons
def _describe(python: Path) -> dict | None:
    try:
        p = subprocess.run([str(python), "-I", "-S", "-c", _PROBE], capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.TimeoutExpired):
        return None
    if p.returncode != 0:
        return None
    info = json.loads(p.stdout)
    libdir = Path(info["libdir"])
    libs = [libdir / info["soname"], libdir / info["multiarch"] / info["soname"]] if ".so" in info["soname"] else []
    info["libpython"] = next((str(lib) for lib in libs if lib.is_file()), None)
    info["python"] = str(python)
    return info


def _other_cpythons() -> list[dict]:
    """CPython 3.10..3.13 interpreters with a shared libpython, one per minor version other than
    the building one's (its libraries are hidden), newest first."""
    seen: dict[int, dict] = {}
    candidates = []
    pyenv_root = Path(os.environ.get("PYENV_ROOT", Path.home() / ".pyenv"))
    candidates += sorted(pyenv_root.glob("versions/*/bin/python3"))
    for minor in SUPPORTED_MINORS:
        for d in ("/usr/local/bin", "/usr/bin"):
            candidates.append(Path(d) / f"python3.{minor}")
    for python in candidates:
        if not python.is_file():
            continue
        info = _describe(python)
        if (info is None or info["impl"] != "cpython" or info["major"] != 3 or info["minor"] not in SUPPORTED_MINORS
                or info["minor"] == BUILD_MINOR or info["libpython"] is None
                or Path(info["base_prefix"]).resolve() == Path(sys.base_prefix).resolve()):
            continue
        seen.setdefault(info["minor"], info)
    return [seen[m] for m in sorted(seen, reverse=True)]


@pytest.fixture(scope="module")
def other_pythons() -> list[dict]:
    found = _other_cpythons()
    if len(found) < 2:
        pytest.skip(f"needs two CPythons 3.10..3.13 with a shared libpython besides the building 3.{BUILD_MINOR} "
                    f"(found {[p['python'] for p in found]}; e.g. pyenv install 3.12 3.13 with --enable-shared)")
    return found


# --------------------------------------------------------------------------- the foreign machine
def _hidden_paths(lib_pattern: str) -> tuple[list[Path], list[Path]]:
    """(directories, files) the namespace covers: the building installation, the building python
    if it lives elsewhere (a venv made with --copies), and the system libraries matching
    lib_pattern (a regular expression on the file name)."""
    dirs = [Path(sys.base_prefix).resolve()]
    files = set()
    exe = Path(sys.executable).resolve()
    if dirs[0] not in exe.parents:
        files.add(exe)
    try:
        ldconfig = subprocess.run(["ldconfig", "-p"], capture_output=True, text=True, timeout=30).stdout
    except OSError:
        ldconfig = ""
    for path in re.findall(r"=>\s*(\S+)", ldconfig):
        if re.fullmatch(lib_pattern, Path(path).name):
            files.add(Path(path).resolve())
    libdir = Path(sysconfig.get_config_var("LIBDIR") or "/usr/lib")
    for d in {Path("/usr/lib"), Path("/usr/lib64"), libdir, libdir / (sysconfig.get_config_var("MULTIARCH") or "")}:
        files.update(p.resolve() for p in d.glob("libpython3*") if p.is_file() and re.fullmatch(lib_pattern, p.name))
    return dirs, sorted(f for f in files if not any(d in f.parents for d in dirs))


def _namespace(empty: Path, lib_pattern: str) -> list[str]:
    """A command prefix that runs a program in a mount namespace hiding _hidden_paths(lib_pattern)."""
    if os.geteuid() != 0:
        pytest.skip("needs root for unshare -m and bind mounts")
    if shutil.which("unshare") is None or shutil.which("mount") is None:
        pytest.skip("needs unshare and mount (Debian packages util-linux, mount)")
    dirs, files = _hidden_paths(lib_pattern)
    try:
        building_lib = [str(find_libpython())]
    except Exception:  # noqa: BLE001 -- a static build has none to hide
        building_lib = []
    mounts = [f"mount --bind {empty} {d}" for d in dirs] + [f"mount --bind /dev/null {f}" for f in files]
    # Refuse to run (exit 97) if anything of the building interpreter is still visible.
    checks = [f"! test -f {p}" for p in building_lib + [str(f) for f in files]]
    checks += [f"! test -e {d}/bin" for d in dirs]
    script = "{ " + " && ".join(mounts + checks) + '; } || exit 97; exec "$@"'
    probe = subprocess.run(["unshare", "-m", "sh", "-c", script, "sh", "true"], capture_output=True, text=True)
    if probe.returncode != 0:
        pytest.skip(f"unshare -m with bind mounts does not work here (exit {probe.returncode}: {probe.stderr.strip()[:200]})")
    return ["unshare", "-m", "sh", "-c", script, "sh"]


@pytest.fixture(scope="module")
def foreign(tmp_path_factory) -> list[str]:
    """The foreign machine: no building interpreter, no system libpython of its version."""
    return _namespace(tmp_path_factory.mktemp("empty"), rf"libpython3\.{BUILD_MINOR}\D.*")


@pytest.fixture(scope="module")
def bare_machine(tmp_path_factory) -> list[str]:
    """A machine without any shared libpython in the system library directories either."""
    return _namespace(tmp_path_factory.mktemp("empty"), r"libpython3.*")


def _run(prefix: list[str], args: list[str], tmp: Path, **env: str) -> subprocess.CompletedProcess:
    base = {"PATH": "/usr/bin:/bin", "HOME": str(tmp), "HYDROARM_PYTHON_VERBOSE": "1"}
    return subprocess.run(prefix + args, capture_output=True, text=True, env={**base, **env}, timeout=120)


# --------------------------------------------------------------------------- the C host
@pytest.fixture(scope="module")
def arm_fmus(fmu_dir, tmp_path_factory):
    """name -> (unzipped dir, model description) for the four FMUs."""
    from fmpy import read_model_description

    out = {}
    for name in RUNS:
        d = _extract(fmu_dir / f"{name}.fmu", tmp_path_factory.mktemp(f"x_{name}"))
        out[name] = (d, read_model_description(str(d)))
    return out


@pytest.fixture(scope="module")
def c_hosts(arm_fmus, tmp_path_factory) -> dict[str, Path]:
    """One fmi2_host per FMU, compiled with that FMU's value references."""
    cc = find_c_compiler()
    if cc is None:
        pytest.skip("no C compiler (cc / $CC / the ziglang package) to build tests/data/fmi2_host.c")
    hosts = {}
    d = tmp_path_factory.mktemp("hosts")
    for name, run in RUNS.items():
        vr = {v.name: v.valueReference for v in arm_fmus[name][1].modelVariables}
        exe = d / f"host_{name}"
        build = subprocess.run(cc + ["-O1", f"-DHOST_VR_K={vr[run['k'][0]]}", f"-DHOST_VR_U={vr[run['u'][0]]}",
                                     f"-DHOST_VR_Y={vr[run['y']]}", "-o", str(exe), str(DATA / "fmi2_host.c"), "-ldl", "-lm"],
                               capture_output=True, text=True, env=c_compiler_env(cc), timeout=300)
        assert build.returncode == 0, build.stderr
        hosts[name] = exe
    return hosts


@pytest.fixture(scope="module")
def home_results(fmu_dir) -> dict[str, float]:
    """y after the run, computed at home by fmpy in this process (the building interpreter)."""
    from fmpy import simulate_fmu

    out = {}
    for name, run in RUNS.items():
        res = simulate_fmu(str(fmu_dir / f"{name}.fmu"), stop_time=run["nsteps"] * run["dt"], step_size=run["dt"],
                           output_interval=run["dt"], start_values={run["k"][0]: run["k"][1], run["u"][0]: run["u"][1]},
                           output=[run["y"]])
        out[name] = float(res[run["y"]][-1])
    return out


def _host_args(name: str, arm_fmus, c_hosts, k=None, u=None) -> list[str]:
    d, md = arm_fmus[name]
    run = RUNS[name]
    so = d / "binaries/linux64" / f"{md.coSimulation.modelIdentifier}.so"
    k = run["k"][1] if k is None else k
    u = run["u"][1] if u is None else u
    return [str(c_hosts[name]), str(so), str(d / "resources"), md.guid, str(k), str(u), str(run["nsteps"]), str(run["dt"])]


def _check_ran(p: subprocess.CompletedProcess, name: str, expected_y: float) -> None:
    assert p.returncode == 0, f"{name}: exit {p.returncode}\n{p.stdout}\n{p.stderr}"
    r = _parse_host(p.stdout)
    assert r["fmu0 instantiate"] == "ok" and r["fmu0 exitInitializationMode"] == "0", p.stdout
    assert all(r[f"fmu0 doStep[{i}]"] == "0" for i in range(RUNS[name]["nsteps"])), p.stdout
    assert float(r["fmu0 y"]) == pytest.approx(expected_y, rel=HOST_VS_FMPY_REL, abs=0.0), name
    assert r["fmu0 terminate"] == "0" and "done" in p.stdout


def test_every_model_description_says_where_its_python_comes_from(fmu_dir):
    from fmpy import read_model_description

    from fmu_build.builder import RUNTIME_NOTE

    for name in RUNS:
        description = read_model_description(str(fmu_dir / f"{name}.fmu")).description
        assert description.endswith(". " + RUNTIME_NOTE) and description.count(RUNTIME_NOTE) == 1, description


@pytest.mark.parametrize("root, expected", [
    ('<fmiModelDescription fmiVersion="2.0" modelName="A">', None),
    ('<fmiModelDescription fmiVersion="2.0" description="Arm &amp; &quot;valve&quot;" modelName="A">', 'Arm & "valve". '),
])
def test_runtime_note_is_added_once_and_nothing_else_changes(root, expected, tmp_path):
    import zipfile

    from fmpy import read_model_description

    from fmu_build.builder import RUNTIME_NOTE, add_runtime_note

    fmu = tmp_path / "A.fmu"
    xml = f'<?xml version="1.0" encoding="UTF-8"?>\n{root}\n\t<CoSimulation modelIdentifier="A"/>\n\t<ModelVariables/>\n' \
          '\t<ModelStructure/>\n</fmiModelDescription>\n'
    with zipfile.ZipFile(fmu, "w") as z:
        z.writestr("modelDescription.xml", xml)
        z.writestr("resources/x.txt", "kept")
    add_runtime_note(fmu)
    add_runtime_note(fmu)  # idempotent
    with zipfile.ZipFile(fmu) as z:
        new_xml = z.read("modelDescription.xml").decode()
        assert z.read("resources/x.txt") == b"kept"
    assert read_model_description(str(fmu), validate=False).description == (expected or "") + RUNTIME_NOTE
    assert new_xml.replace(new_xml[new_xml.index("<fmiModelDescription"):new_xml.index(">", new_xml.index("<fmiModelDescription"))], "") == \
        xml.replace(root[:-1], "")  # only the root element's start tag changed


def test_the_foreign_machine_hides_the_building_interpreter(foreign, tmp_path):
    p = _run(foreign, [sys.executable, "-c", "print(1)"], tmp_path)
    assert p.returncode != 0 and p.returncode != 97, p.stdout + p.stderr


@pytest.mark.parametrize("name", list(RUNS))
def test_c_host_with_another_python_first_on_path(name, foreign, other_pythons, arm_fmus, c_hosts, home_results, tmp_path):
    other = other_pythons[0]
    p = _run(foreign, _host_args(name, arm_fmus, c_hosts), tmp_path,
             PATH=f"{Path(other['python']).parent}:/usr/bin:/bin")
    _check_ran(p, name, home_results[name])
    assert f"from {other['libpython']}" in p.stderr and "via python3 on PATH, initialised by this FMU" in p.stderr, p.stderr


@pytest.mark.parametrize("name", list(RUNS))
def test_c_host_with_hydroarm_python_naming_a_third(name, foreign, other_pythons, arm_fmus, c_hosts, home_results, tmp_path):
    third = other_pythons[-1]
    p = _run(foreign, _host_args(name, arm_fmus, c_hosts), tmp_path, HYDROARM_PYTHON=third["python"],
             PATH=f"{Path(other_pythons[0]['python']).parent}:/usr/bin:/bin")  # named one wins over PATH
    _check_ran(p, name, home_results[name])
    assert f"from {third['libpython']}" in p.stderr and "via HYDROARM_PYTHON" in p.stderr, p.stderr


def test_c_host_with_hydroarm_python_naming_a_libpython(foreign, other_pythons, arm_fmus, c_hosts, home_results, tmp_path):
    lib = other_pythons[1]["libpython"]
    p = _run(foreign, _host_args("HydraulicArm", arm_fmus, c_hosts), tmp_path, HYDROARM_PYTHON=lib)
    _check_ran(p, "HydraulicArm", home_results["HydraulicArm"])
    assert f"from {lib}" in p.stderr, p.stderr


def test_bad_input_on_the_foreign_machine_is_fmi2error(foreign, other_pythons, arm_fmus, c_hosts, tmp_path):
    p = _run(foreign, _host_args("HydraulicArm", arm_fmus, c_hosts, u="nan"), tmp_path,
             HYDROARM_PYTHON=other_pythons[0]["python"])
    assert p.returncode == 0, p.stdout + p.stderr
    r = _parse_host(p.stdout)
    assert r["fmu0 setReal_u"] == "3", p.stdout  # the NaN current is refused, the old value kept
    assert "status=3 category=logStatusError msg=input i_valve = nan rejected: must be finite" in p.stdout, p.stdout
    # and a NaN parameter fails the initialisation and the step with fmi2Error, never fatal
    p = _run(foreign, _host_args("HydraulicArm", arm_fmus, c_hosts, k="nan"), tmp_path,
             HYDROARM_PYTHON=other_pythons[0]["python"])
    assert p.returncode == 0, p.stdout + p.stderr
    r = _parse_host(p.stdout)
    assert r["fmu0 exitInitializationMode"] == "3" and r["fmu0 doStep[0]"] == "3", p.stdout
    assert "msg=doStep refused: M = nan: must be finite" in p.stdout, p.stdout
    assert r["fmu0 reset"] == "0" and r["fmu0 afterReset_doStep"] == "0"


def test_no_usable_python_is_fmi2error_naming_every_candidate(bare_machine, arm_fmus, c_hosts, tmp_path):
    """PATH has only the system python3 (if any), whose libpython is hidden; no soname loads."""
    p = _run(bare_machine, _host_args("HydraulicArm", arm_fmus, c_hosts), tmp_path)
    assert p.returncode == 4, f"exit {p.returncode} (4 = fmi2Instantiate returned NULL)\n{p.stdout}\n{p.stderr}"
    assert "fmu0 instantiate=NULL" in p.stdout
    log = next(line for line in p.stdout.splitlines() if line.startswith("LOG fmu0"))
    assert "status=3 category=logStatusError msg=fmi2Instantiate: no usable CPython 3.10..3.13 found; tried: " in log
    assert "HYDROARM_PYTHON: not set" in log
    assert re.search(r"the building interpreter \S+: \S+libpython3\.%d\S* is gone" % BUILD_MINOR, log), log
    assert "python3 on PATH" in log
    for minor in SUPPORTED_MINORS:
        assert f"libpython3.{minor}.so.1.0: " in log, log  # dlopen's reason follows


def test_too_old_python_is_a_plain_error(foreign, arm_fmus, c_hosts, tmp_path):
    old = next((p for p in sorted(Path(os.environ.get("PYENV_ROOT", Path.home() / ".pyenv")).glob("versions/3.[0-9].*/bin/python3"))), None)
    old = old or next((Path(p) for p in (shutil.which("python3.9"), shutil.which("python3.8")) if p), None)
    if old is None:
        pytest.skip("no CPython older than 3.10 installed (e.g. pyenv install 3.9)")
    p = _run(foreign, _host_args("HydraulicArm", arm_fmus, c_hosts), tmp_path, HYDROARM_PYTHON=str(old))
    assert p.returncode == 4, p.stdout + p.stderr
    assert re.search(rf"HYDROARM_PYTHON={re.escape(str(old))}: Python 3\.\d is outside the supported 3\.10\.\.3\.13", p.stdout), p.stdout


# --------------------------------------------------------------------------- python_runtime.c alone
_SHOW = ("import sys, os, math, json, zlib, ctypes\n"  # extension modules resolve against the global libpython
         "print('python', '%d.%d' % sys.version_info[:2], sys.prefix, sys.base_prefix, os.environ.get('PYTHONHOME'), "
         "sep='|', flush=True)")


@pytest.fixture(scope="module")
def runtime_probe(tmp_path_factory) -> Path:
    """tests/data/python_runtime_probe.c linked with python_runtime.c as the shim builds it."""
    cc = find_c_compiler()
    if cc is None:
        pytest.skip("no C compiler (cc / $CC / the ziglang package) to build tests/data/python_runtime_probe.c")
    try:
        libpython = find_libpython()
    except Exception:  # noqa: BLE001 -- a static build: the runtime then skips that candidate
        libpython = None
    exe = tmp_path_factory.mktemp("rtprobe") / "python_runtime_probe"
    runtime_c = [str(p) for p in PYTHON_RUNTIME_SOURCES if p.suffix == ".c"]
    build = subprocess.run(cc + ["-O1", "-Wall", "-Wextra", f"-I{NATIVE_DIR}", *building_interpreter_defines(libpython),
                                 "-o", str(exe), str(DATA / "python_runtime_probe.c"), *runtime_c, "-ldl"],
                           capture_output=True, text=True, env=c_compiler_env(cc), timeout=300)
    assert build.returncode == 0, build.stderr
    return exe


def _shown(p: subprocess.CompletedProcess) -> list[str]:
    line = next((x for x in p.stdout.splitlines() if x.startswith("python|")), None)
    assert p.returncode == 0 and line is not None, p.stdout + p.stderr
    return line.split("|")[1:]


def test_at_home_the_building_interpreter_runs_with_its_base_prefix_not_the_venv(runtime_probe, tmp_path):
    p = _run([], [str(runtime_probe), _SHOW], tmp_path)
    version, prefix, base_prefix, home_env = _shown(p)
    assert version == "%d.%d" % sys.version_info[:2]
    assert prefix == base_prefix == sys.base_prefix  # not sys.prefix of this (venv) process
    assert "owned=1" in p.stdout and "via the building interpreter" in p.stderr, p.stdout + p.stderr


def test_each_other_python_runs_with_its_own_prefix_despite_a_foreign_pythonhome(foreign, other_pythons, runtime_probe,
                                                                                 tmp_path):
    for other in other_pythons:
        p = _run(foreign, [str(runtime_probe), _SHOW], tmp_path, HYDROARM_PYTHON=other["python"],
                 PYTHONHOME="/nonexistent/home/of/another/python")
        version, prefix, base_prefix, home_env = _shown(p)
        assert version == f"3.{other['minor']}" and prefix == base_prefix == other["base_prefix"], p.stdout
        assert home_env == "None", p.stdout  # the FMU's os.environ does not carry a PYTHONHOME of ours
        assert "PYTHONHOME after=/nonexistent/home/of/another/python" in p.stdout  # the host's, restored
        assert f"version=0x030{other['minor']:x}" in p.stdout and "owned=1" in p.stdout, p.stdout


def test_a_host_that_links_a_libpython_gets_that_one_initialised(foreign, other_pythons, tmp_path):
    """A C/C++ host linked against libpython but not starting it: a second libpython in the
    process would clash, so the runtime initialises the one already there (and ignores PATH)."""
    cc = find_c_compiler()
    if cc is None:
        pytest.skip("no C compiler (cc / $CC / the ziglang package) to build tests/data/python_runtime_probe.c")
    linked, on_path = other_pythons[-1], other_pythons[0]
    libdir = Path(linked["libpython"]).parent
    exe = tmp_path / "linked_probe"
    runtime_c = [str(p) for p in PYTHON_RUNTIME_SOURCES if p.suffix == ".c"]
    build = subprocess.run(cc + ["-O1", f"-I{NATIVE_DIR}", "-o", str(exe), str(DATA / "python_runtime_probe.c"), *runtime_c,
                                 "-ldl", "-Wl,--no-as-needed", f"-L{libdir}", f"-lpython3.{linked['minor']}",
                                 f"-Wl,-rpath,{libdir}",
                                 # zig links for glibc 2.17; libpython's newer symbol versions are the loader's business
                                 "-Wl,--allow-shlib-undefined"], capture_output=True, text=True, env=c_compiler_env(cc), timeout=300)
    assert build.returncode == 0, build.stderr
    p = _run(foreign, [str(exe), _SHOW], tmp_path, PATH=f"{Path(on_path['python']).parent}:/usr/bin:/bin")
    version, prefix, base_prefix, _ = _shown(p)
    assert version == f"3.{linked['minor']}" and prefix == linked["base_prefix"], p.stdout
    assert "already loaded in the process" in p.stdout and "owned=1" in p.stdout, p.stdout


# --------------------------------------------------------------------------- fmpy in-process
_FMPY_SCRIPT = r"""
import json, os, sys
from fmpy import simulate_fmu
runs = json.loads(sys.argv[1])
out = {"version": "%d.%d" % sys.version_info[:2]}
for name, (fmu, run) in runs.items():
    res = simulate_fmu(fmu, stop_time=run["nsteps"] * run["dt"], step_size=run["dt"], output_interval=run["dt"],
                       start_values={run["k"][0]: run["k"][1], run["u"][0]: run["u"][1]}, output=[run["y"]])
    out[name] = float(res[run["y"]][-1])
print(json.dumps(out), flush=True)
"""


def _fmpy_venv(python: str, minor: int, cache_root: Path) -> Path:
    """A venv of that interpreter with our fmpy version, made once and kept in the pytest cache."""
    fmpy_version = metadata.version("fmpy")
    venv = cache_root / f"py3.{minor}-fmpy{fmpy_version}"
    py = venv / "bin" / "python"
    if py.is_file() and subprocess.run([str(py), "-c", "import fmpy"], capture_output=True).returncode == 0:
        return py
    shutil.rmtree(venv, ignore_errors=True)
    made = subprocess.run([python, "-m", "venv", str(venv)], capture_output=True, text=True, timeout=300)
    if made.returncode != 0:
        pytest.skip(f"cannot create a venv with {python}: {made.stderr.strip()[-300:]}")
    pip = subprocess.run([str(py), "-m", "pip", "install", "-q", f"fmpy=={fmpy_version}"],
                         capture_output=True, text=True, timeout=900)
    if pip.returncode != 0:
        shutil.rmtree(venv, ignore_errors=True)
        pytest.skip(f"pip cannot install fmpy=={fmpy_version} for Python 3.{minor}: {pip.stderr.strip()[-300:]}")
    return py


@pytest.mark.slow
def test_fmpy_in_process_under_two_other_pythons(request, tmp_path_factory, foreign, other_pythons, fmu_dir, home_results, tmp_path):
    cache = getattr(request.config, "cache", None)  # absent under -p no:cacheprovider
    cache_root = Path(cache.mkdir("hydroarm_fmpy_venvs")) if cache else tmp_path_factory.mktemp("fmpy_venvs")
    runs = json.dumps({name: (str(fmu_dir / f"{name}.fmu"), run) for name, run in RUNS.items()})
    for other in other_pythons[:2]:
        py = _fmpy_venv(other["python"], other["minor"], cache_root)
        p = _run(foreign, [str(py), "-c", _FMPY_SCRIPT, runs], tmp_path)
        assert p.returncode == 0, f"Python 3.{other['minor']}: exit {p.returncode}\n{p.stdout}\n{p.stderr}"
        got = json.loads(p.stdout.strip().splitlines()[-1])
        assert got["version"] == f"3.{other['minor']}"
        assert f"the Python 3.{other['minor']} already running in this process" in p.stderr, p.stderr
        for name in RUNS:
            assert got[name] == home_results[name], (other["minor"], name)  # same host, same times: bit for bit
