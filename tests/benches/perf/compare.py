#!/usr/bin/env python3
"""The seed's gradient problem in what users use today: diffrax and CasADi.

The same problem as adrift's perf bench: the single-track car with
magic-formula tyres (the built-in sedan), a 1 degree step steer at 25 m/s,
t = 0..4 s from rest, the final yaw rate and its gradient with respect to
all 15 parameters. diffrax: Dopri5 at rtol 1e-9, atol 1e-11 (its default
checkpointed reverse mode for the gradient, ForwardMode for one JVP).
CasADi: the cvodes integrator at the same tolerances (forward and adjoint
sensitivities by SUNDIALS).

And the stiff case of the perf table: the same car at 0.1 m/s (its fastest
mode ~1300 1/s), the same step steer and tolerances, in diffrax's Kvaerno5
(an L-stable ESDIRK like adrift's KenCarp4) and CasADi's cvodes (BDF).

Not part of CI or `cargo test`. To run it:

    python3 -m venv /tmp/adrift-compare
    /tmp/adrift-compare/bin/pip install "jax[cpu]" diffrax casadi
    /tmp/adrift-compare/bin/python tests/benches/perf/compare.py

It prints warm medians and first-call times (the first call includes
tracing and compilation) and writes them to tests/benches/perf/python.json,
which `cargo bench -p adrift-tests --bench perf` then puts beside adrift's
numbers (run both on the same machine).
"""

import json
import os
import platform
import statistics
import time

G = 9.81
NAMES = [
    "mass", "yaw_inertia", "lf", "lr", "speed",
    "front_tyre.b", "front_tyre.c", "front_tyre.e", "front_tyre.mu",
    "rear_tyre.b", "rear_tyre.c", "rear_tyre.e", "rear_tyre.mu",
    "rear_scale", "steer",
]
SEDAN = [1500.0, 2250.0, 1.2, 1.5, 25.0, 8.0, 1.3, 0.97, 1.0,
         12.0, 1.3, 0.97, 1.0, 1.0, 0.017453292519943295]
T_END, RTOL, ATOL = 4.0, 1e-9, 1e-11
REAR = NAMES.index("rear_scale")
SPEED = NAMES.index("speed")
CRAWL = 0.1


def rhs(x, p, lib):
    """The notebook's single-track right-hand side, written with `lib`'s
    atan/atan2/sin (jax.numpy or casadi)."""
    m, iz, lf, lr, u, bf, cf, ef, muf, br, cr, er, mur, kr, steer = (p[i] for i in range(15))
    v, r = x[0], x[1]
    l = lf + lr
    fzf, fzr = m * G * lr / l, m * G * lf / l

    def pacejka(alpha, fz, b, c, e, mu):
        xx = b * alpha
        return -mu * fz * lib.sin(c * lib.arctan(xx - e * (xx - lib.arctan(xx))))

    af = lib.arctan2(v + lf * r, u) - steer
    ar = lib.arctan2(v - lr * r, u)
    fyf = pacejka(af, fzf, bf, cf, ef, muf)
    fyr = kr * pacejka(ar, fzr, br, cr, er, mur)
    return [(fyf + fyr) / m - u * r, (lf * fyf - lr * fyr) / iz]


def timed(f, repeats):
    """(first call, warm median) of f(), in seconds."""
    t0 = time.perf_counter()
    f()
    first = time.perf_counter() - t0
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        f()
        times.append(time.perf_counter() - t0)
    return first, statistics.median(times)


def cpu():
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def run_diffrax(results, gradient):
    import jax
    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp
    import diffrax
    results.setdefault("versions", {}).update(jax=jax.__version__, diffrax=diffrax.__version__)

    def final_yaw_rate(p, adjoint):
        term = diffrax.ODETerm(lambda t, x, p: jnp.stack(rhs(x, p, jnp)))
        sol = diffrax.diffeqsolve(
            term, diffrax.Dopri5(), t0=0.0, t1=T_END, dt0=None, y0=jnp.zeros(2), args=p,
            stepsize_controller=diffrax.PIDController(rtol=RTOL, atol=ATOL),
            saveat=diffrax.SaveAt(t1=True), max_steps=100_000, adjoint=adjoint)
        return sol.ys[-1, 1]

    p = jnp.array(SEDAN)
    primal = jax.jit(lambda p: final_yaw_rate(p, diffrax.RecursiveCheckpointAdjoint()))
    grad = jax.jit(jax.grad(lambda p: final_yaw_rate(p, diffrax.RecursiveCheckpointAdjoint())))
    e = jnp.zeros(15).at[REAR].set(1.0)
    fwd = jax.jit(lambda p: jax.jvp(lambda q: final_yaw_rate(q, diffrax.ForwardMode()), (p,), (e,))[1])
    for key, f in [("diffrax_primal", primal), ("diffrax_adjoint", grad), ("diffrax_forward", fwd)]:
        first, warm = timed(lambda: jax.block_until_ready(f(p)), 50)
        results[key] = {"first_call_s": first, "median_s": warm}
    gradient["diffrax_adjoint"] = float(grad(p)[REAR])
    gradient["diffrax_forward"] = float(fwd(p))

    # The stiff case: Kvaerno5 on the car at a crawl.
    def stiff_run(p):
        term = diffrax.ODETerm(lambda t, x, p: jnp.stack(rhs(x, p, jnp)))
        return diffrax.diffeqsolve(
            term, diffrax.Kvaerno5(), t0=0.0, t1=T_END, dt0=None, y0=jnp.zeros(2), args=p,
            stepsize_controller=diffrax.PIDController(rtol=RTOL, atol=ATOL),
            saveat=diffrax.SaveAt(t1=True), max_steps=100_000,
            adjoint=diffrax.RecursiveCheckpointAdjoint())

    crawl = p.at[SPEED].set(CRAWL)
    sprimal = jax.jit(lambda p: stiff_run(p).ys[-1, 1])
    sgrad = jax.jit(jax.grad(lambda p: stiff_run(p).ys[-1, 1]))
    for key, f in [("diffrax_stiff_primal", sprimal), ("diffrax_stiff_adjoint", sgrad)]:
        first, warm = timed(lambda: jax.block_until_ready(f(crawl)), 20)
        results[key] = {"first_call_s": first, "median_s": warm}
    results["diffrax_stiff_primal"]["steps"] = int(stiff_run(crawl).stats["num_accepted_steps"])
    gradient["diffrax_stiff_adjoint"] = float(sgrad(crawl)[REAR])


def run_casadi(results, gradient):
    import casadi as ca
    results.setdefault("versions", {})["casadi"] = ca.__version__

    x = ca.SX.sym("x", 2)
    p = ca.SX.sym("p", 15)
    ode = ca.vertcat(*rhs(x, p, ca))
    opts = {"abstol": ATOL, "reltol": RTOL}
    # CasADi ≥ 3.6 takes the time grid as arguments.
    F = ca.integrator("F", "cvodes", {"x": x, "p": p, "ode": ode}, 0.0, T_END, opts)
    P = ca.MX.sym("P", 15)
    r = F(x0=ca.DM.zeros(2), p=P)["xf"][1]
    e = ca.DM.zeros(15)
    e[REAR] = 1.0
    primal = ca.Function("primal", [P], [r])
    grad = ca.Function("grad", [P], [ca.gradient(r, P)])
    fwd = ca.Function("fwd", [P], [ca.jtimes(r, P, e)])
    p0 = ca.DM(SEDAN)
    for key, f in [("casadi_primal", primal), ("casadi_adjoint", grad), ("casadi_forward", fwd)]:
        first, warm = timed(lambda: f(p0), 30)
        results[key] = {"first_call_s": first, "median_s": warm}
    gradient["casadi_adjoint"] = float(grad(p0)[REAR])
    gradient["casadi_forward"] = float(fwd(p0))

    # The stiff case: cvodes (BDF, Newton) on the car at a crawl.
    crawl = list(SEDAN)
    crawl[SPEED] = CRAWL
    c0 = ca.DM(crawl)
    for key, f in [("casadi_stiff_primal", primal), ("casadi_stiff_adjoint", grad)]:
        first, warm = timed(lambda: f(c0), 20)
        results[key] = {"first_call_s": first, "median_s": warm}
    gradient["casadi_stiff_adjoint"] = float(grad(c0)[REAR])


def main():
    results = {}
    gradient = {}
    for name, run in [("diffrax", run_diffrax), ("CasADi", run_casadi)]:
        try:
            run(results, gradient)
        except ImportError as e:
            print(f"{name}: not installed ({e}); see the docstring")
    versions = ", ".join(f"{k} {v}" for k, v in results.get("versions", {}).items())
    machine = f"{time.strftime('%Y-%m-%d')}, {cpu()}, {os.cpu_count()} cores, Python {platform.python_version()}, {versions}"
    results["machine"] = machine
    results["gradient"] = gradient
    print(machine)
    for k, v in results.items():
        if isinstance(v, dict) and "median_s" in v:
            print(f"{k:18} warm median {v['median_s'] * 1e3:9.3f} ms   first call {v['first_call_s'] * 1e3:9.1f} ms")
    for k, v in gradient.items():
        print(f"{k:18} d r(4 s)/d rear_scale = {v:.10e}")
    out = os.path.join(os.path.dirname(os.path.abspath(__file__)), "python.json")
    with open(out, "w") as f:
        json.dump(results, f, indent=1)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
