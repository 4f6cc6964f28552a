"""The bouncing ball of tests/data/me_ball_fmu.c as an FMI 2.0 Model Exchange FMU, built in the
test session: the master's Model Exchange stepping is checked on it against closed-form answers
(tests/orchestrator/test_master_model_exchange.py), and our C Model Exchange host runs it
(tests/test_model_exchange_host.py), independently of the plant and of our native layer."""
import re
import subprocess
import zipfile
from pathlib import Path

import pytest

from fmu_build.native_shim import PLATFORM_FOLDERS, TARGETS, c_compiler_env, find_c_compiler, fmi3_header_dir

DATA = Path(__file__).resolve().parent / "data"
G = 9.81  # m/s^2, the ball's default gravity (me_ball_modelDescription.xml)
E = 0.7  # its default restitution
H0 = 1.0  # m, its default start height


def build_me_ball(dest: Path, targets=("x86_64-linux",), fmi_version: str = "2.0") -> Path:
    """MeBall.fmu (FMI 2.0) or MeBall3.fmu (FMI 3.0) in dest with a binary for each target
    (TARGETS' names), on the FMI headers that fmpy ships (fmpy/c-code, where fmi3_header_dir
    finds them). The FMI 3.0 build gets a stub returning fmi3Error for every function of the
    standard's fmi3FunctionTypes.h that me_ball_fmu3.c does not define (fmpy binds them all)."""
    dest.mkdir(parents=True, exist_ok=True)
    name, source, description = (("MeBall", "me_ball_fmu.c", "me_ball_modelDescription.xml") if fmi_version == "2.0" else
                                 ("MeBall3", "me_ball_fmu3.c", "me_ball3_modelDescription.xml"))
    sources = [DATA / source]
    if fmi_version == "3.0":
        sources.append(dest / "me_ball_fmu3_stubs.c")
        sources[-1].write_text(fmi3_stubs((DATA / source).read_text()))
    fmu = dest / f"{name}.fmu"
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as archive:
        archive.write(DATA / description, "modelDescription.xml")
        for target_name in targets:
            target = TARGETS[target_name]
            cc = find_c_compiler(target)
            if cc is None:
                pytest.fail(f"no C compiler for {target_name}: the ziglang package, a hydroarm dependency, is missing "
                        "(a skip is allowed only for a system package: tests/system_packages.py)")
            library = dest / f"{name}.{target_name}{target.suffix}"
            flags = ["-shared", "-O1", "-ffp-contract=off", "-Wall", "-Wextra", "-Werror"] + ([] if target.is_windows else ["-fPIC"])
            p = subprocess.run(cc + flags + [f"-I{fmi3_header_dir()}", f"-I{DATA}", "-o", str(library), *map(str, sources), "-lm"],
                               capture_output=True, text=True, env=c_compiler_env(cc), timeout=600, cwd=dest)
            assert p.returncode == 0, p.stderr
            archive.write(library, f"binaries/{PLATFORM_FOLDERS[fmi_version][target_name]}/{name}{target.suffix}")
    return fmu


def fmi3_stubs(defined_in: str) -> str:
    """C definitions returning fmi3Error (NULL, nothing) of every function of fmi3FunctionTypes.h
    not defined in the C text defined_in."""
    defined = set(re.findall(r"^\S[^(;]*\b(fmi3\w+)\(", defined_in, re.M))
    header = (fmi3_header_dir() / "fmi3FunctionTypes.h").read_text()
    out = ['#include "fmi3Functions.h"', ""]
    for result, name, params in re.findall(r"typedef\s+(\w+)\s+(fmi3\w+)TYPE\s*\(([^)]*)\);", header):
        if name in defined:
            continue
        names = [re.sub(r"\[\]$", "", p.split()[-1]).lstrip("*") for p in params.split(",") if p.strip() not in ("", "void")]
        body = " ".join(f"(void){n};" for n in names)
        ret = {"void": "", "fmi3Instance": "return NULL;", "fmi3Status": "return fmi3Error;"}.get(result, 'return "";')
        out.append(f"{'const char*' if result == 'fmi3String' else result} {name}({params.strip() or 'void'}) {{ {body} {ret} }}")
    return "\n".join(out) + "\n"


class BallMotion:
    """The ball's motion in closed form, event by event: der(h) = v, der(v) = a (a = -g + a_in,
    constant between the times where a_in, a kick or a bounce changes something). Independent
    of any integrator: each flight is a parabola whose landing time solves a quadratic."""

    def __init__(self, h=H0, v=0.0, g=G, e=E):
        self.h, self.v, self.t, self.g, self.e = h, v, 0.0, g, e
        self.bounce_times = []

    def fly(self, until: float, a_in: float = 0.0) -> None:
        """Advance to t = until under a constant a_in, bouncing at each landing."""
        a = -self.g + a_in
        assert a < 0, "the closed form here assumes the ball falls back"
        while True:
            # h + v tau + a tau^2 / 2 = 0: its positive root (a < 0), written without cancellation
            disc = (self.v * self.v - 2.0 * a * self.h) ** 0.5
            tau = (self.v + disc) / -a if self.v >= 0 else 2.0 * self.h / (disc - self.v)
            if self.t + tau > until:
                dt = until - self.t
                self.h += self.v * dt + 0.5 * a * dt * dt
                self.v += a * dt
                self.t = until
                return
            self.t += tau
            self.v = -self.e * (self.v + a * tau)
            self.h = 0.0
            self.bounce_times.append(self.t)

    def kick(self, dv: float) -> None:
        self.v += dv
