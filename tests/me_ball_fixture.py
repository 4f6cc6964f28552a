"""The bouncing ball of tests/data/me_ball_fmu.c as an FMI 2.0 Model Exchange FMU, built in the
test session: the master's Model Exchange stepping is checked on it against closed-form answers
(tests/orchestrator/test_model_exchange.py), and our C Model Exchange host runs it
(tests/test_model_exchange_host.py), independently of the plant and of our native layer."""
import subprocess
import zipfile
from pathlib import Path

import pytest

from fmu_build.native_shim import PLATFORM_FOLDERS, TARGETS, c_compiler_env, find_c_compiler, fmi3_header_dir

DATA = Path(__file__).resolve().parent / "data"
G = 9.81  # m/s^2, the ball's default gravity (me_ball_modelDescription.xml)
E = 0.7  # its default restitution
H0 = 1.0  # m, its default start height


def build_me_ball(dest: Path, targets=("x86_64-linux",)) -> Path:
    """MeBall.fmu in dest with a binary for each target (TARGETS' names). The FMI 2.0 headers are
    fmpy's (fmpy/c-code, where fmi3_header_dir finds the FMI 3.0 ones)."""
    dest.mkdir(parents=True, exist_ok=True)
    fmu = dest / "MeBall.fmu"
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as archive:
        archive.write(DATA / "me_ball_modelDescription.xml", "modelDescription.xml")
        for name in targets:
            target = TARGETS[name]
            cc = find_c_compiler(target)
            if cc is None:
                pytest.skip(f"no C compiler for {name} (the ziglang package, a hydroarm dependency)")
            library = dest / f"MeBall.{name}{target.suffix}"
            flags = ["-shared", "-O1", "-ffp-contract=off", "-Wall", "-Wextra", "-Werror"] + ([] if target.is_windows else ["-fPIC"])
            p = subprocess.run(cc + flags + [f"-I{fmi3_header_dir()}", "-o", str(library), str(DATA / "me_ball_fmu.c"), "-lm"],
                               capture_output=True, text=True, env=c_compiler_env(cc), timeout=600, cwd=dest)
            assert p.returncode == 0, p.stderr
            archive.write(library, f"binaries/{PLATFORM_FOLDERS['2.0'][name]}/MeBall{target.suffix}")
    return fmu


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
