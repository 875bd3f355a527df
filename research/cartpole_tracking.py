"""The cart-pole controllers of the thesis, side by side, and the numbers the models take.

    python3 research/cartpole_tracking.py                  # the README table (markdown)
    python3 research/cartpole_tracking.py --sine-reference # cartpole_sine.yaml's coefficients
    python3 research/cartpole_tracking.py --pid-gains      # cartpole_pid.yaml's gains

Every run: the generated C controller at 100 Hz on the Python reference plant (RK4, 1 ms),
through ``modelgen.sim.simulate``. Variants of a model (Ackermann instead of dlqr, x alone as the
sine reference) are written to a temporary folder by editing the model text.
"""

from __future__ import annotations

import argparse
import re
import sys
import tempfile
from pathlib import Path

import control
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from modelgen.control.design import pid_closed_loop  # noqa: E402
from modelgen.pipeline import build  # noqa: E402
from modelgen.sim.simulate import initial_state, settle_time, simulate  # noqa: E402
from modelgen.sim.tracking import tracking_errors  # noqa: E402

W = 2.0  # rad/s of the thesis's sine
#: PID design: dlqr weights on the augmented state [x, x_dot, theta, theta_dot, z_x, z_theta]
PID_Q = np.diag([20.0, 0.0, 9.0, 0.0, 20.0, 0.0])
PID_R = 1.0


def sine_reference() -> dict[str, float]:
    """Steady state of the linearisation at upright for x = 0.3 sin(2t): Im(X e^{2jt})."""
    b = build(ROOT / "models" / "cartpole.yaml")
    lin = b.analysis.linearization
    G = np.linalg.solve(1j * W * np.eye(4) - lin.A, lin.B)[:, 0]
    U = 0.3 / G[0]
    X = G * U
    # Im(c e^{jwt}) = Re(c) sin(wt) + Im(c) cos(wt); theta is in phase with x, theta_dot
    # with x_dot (the imaginary/real parts printed as 0 are below 1e-15)
    return {"THETA_S": float(X[2].real), "THETA_DOT_C": float(X[3].imag),
            "F_S": float(U.real), "F_C": float(U.imag)}


def pid_gains() -> dict[str, dict[str, float]]:
    """dlqr on the augmented discrete system (integrators of x and theta), as summed PIDs.

    The augmented feedback [Kx, Ki] is exactly two PIDs (kp, kd on the coordinate and its
    velocity, ki on the integral); the generated controller integrates before it applies the
    gain (z' = z + dt e), so K_pd = Kx - dt Ki C (see modelgen.control.design.pid_closed_loop).
    The integral of theta is not controllable (theta/f has a zero at s = 0: upright at rest
    is theta = 0 whatever the force), so its mode stays at z = 1 and the design gives it
    ki = 0 (printed as ~1e-19, rounded to 0): the theta PID is a PD, the x PID a full PID.
    """
    b = build(ROOT / "models" / "cartpole.yaml")
    d = b.analysis.discrete
    n, idx = d.Ad.shape[0], [0, 2]
    C = np.zeros((2, n))
    C[0, 0] = C[1, 2] = 1.0
    Aa = np.block([[d.Ad, np.zeros((n, 2))], [d.dt * C, np.eye(2)]])
    Ba = np.vstack([d.Bd, np.zeros((2, 1))])
    Ka = np.asarray(control.dlqr(Aa, Ba, PID_Q, PID_R)[0])
    Kx, Ki = Ka[:, :n], Ka[:, n:]
    Kpd = Kx - d.dt * Ki @ C
    eig = np.linalg.eigvals(pid_closed_loop(d.Ad, d.Bd, Kpd, Ki, idx, d.dt))
    assert np.max(np.abs(eig)) <= 1 + 1e-9  # the theta integral stays at z = 1 (see above)
    r = lambda v: float(f"{v:.4g}") if abs(v) > 1e-12 else 0.0  # noqa: E731 - 4 digits
    return {"x": {"kp": r(Kpd[0, 0]), "ki": r(Ki[0, 0]), "kd": r(Kpd[0, 1])},
            "theta": {"kp": r(Kpd[0, 2]), "ki": r(Ki[0, 1]), "kd": r(Kpd[0, 3])}}


def variant(src: Path, tmp: Path, name: str, edits: list[tuple[str, str]]) -> Path:
    text = src.read_text()
    for pat, rep in edits:
        text, n = re.subn(pat, rep, text, flags=re.M)
        assert n, f"{pat!r} not in {src.name}"
    out = tmp / f"{name}.yaml"
    out.write_text(text)
    return out


def row(label: str, path: Path, x0: dict, duration: float) -> str:
    b = build(path)
    run = simulate(b, initial_state(b, x0), duration, plant="python", substeps=10)
    st = settle_time(b, run) if b.spec.control.balance.reference == {} else None
    rms = tracking_errors(b, run)
    theta = float(np.max(np.abs(np.mod(run.x[:, 2] + np.pi, 2 * np.pi) - np.pi)))
    return (f"| {label} | `{path.name if path.parent == ROOT / 'models' else 'variant'}` | "
            + (f"{st:.2f} s" if st is not None else "-") + " | "
            + (f"{rms['x']['rms']:.4f} m" if "x" in rms else "-") + " | "
            + f"{np.max(np.abs(run.u)):.2f} N | {np.max(np.abs(run.x[:, 0])):.3f} m | "
            + f"{theta:.3f} rad |")


def table() -> str:
    m = ROOT / "models"
    lines = ["| controller | model | settle time | RMS x error | peak \\|f\\| | peak \\|x\\| "
             "| peak \\|theta\\| |", "|---|---|---|---|---|---|---|"]
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        acker = variant(m / "cartpole.yaml", tmp, "cartpole_acker",
                        [(r"^    method: dlqr", "    method: acker")])
        x_only = variant(m / "cartpole_sine.yaml", tmp, "cartpole_sine_x",
                         [(r"^      (x_dot|theta|theta_dot|f): .*\n", "")])
        pid_sine = variant(m / "cartpole_pid.yaml", tmp, "cartpole_pid_sine",
                           [(r"^    reference: .*$", "    reference: {x: 0.3*sin(2*t)}")])
        push = {"theta": 0.2}
        cases = [
            ("dlqr balance, theta0 = 0.2 rad", m / "cartpole.yaml", push, 10.0),
            ("Ackermann (poles 0.95) balance, theta0 = 0.2 rad", acker, push, 10.0),
            ("summed PIDs balance, theta0 = 0.2 rad", m / "cartpole_pid.yaml",
             push | {"__noref__": 1}, 10.0),
            ("energy swing-up + dlqr, from down", m / "cartpole.yaml", {}, 15.0),
            ("dlqr, steps 0.25 / -0.25 / 0.15 m", m / "cartpole_steps.yaml", {"theta": 0.0}, 15.0),
            ("summed PIDs, steps", m / "cartpole_pid.yaml", {"theta": 0.0}, 15.0),
            ("dlqr, 0.3 sin(2t), x alone as reference", x_only, {"theta": 0.0}, 15.0),
            ("dlqr, 0.3 sin(2t), state trajectory + feedforward", m / "cartpole_sine.yaml",
             {"theta": 0.0}, 15.0),
            ("summed PIDs, 0.3 sin(2t), x alone", pid_sine, {"theta": 0.0}, 15.0),
        ]
        for label, path, x0, dur in cases:
            if x0.pop("__noref__", None):
                path = variant(path, tmp, "cartpole_pid_balance", [(r"^    reference: .*\n", "")])
            lines.append(row(label, path, x0, dur))
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sine-reference", action="store_true")
    ap.add_argument("--pid-gains", action="store_true")
    a = ap.parse_args()
    if a.sine_reference:
        for k, v in sine_reference().items():
            print(f"{k} = {v!r}")
    elif a.pid_gains:
        print(pid_gains())
    else:
        print(table())


if __name__ == "__main__":
    main()
