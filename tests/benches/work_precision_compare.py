#!/usr/bin/env python3
"""The work-precision problems of `cargo bench -p adrift-tests --bench
work_precision` in what users use today: CasADi's cvodes (BDF, Newton;
forward and adjoint sensitivities by SUNDIALS) and diffrax's Kvaerno5 (an
L-stable ESDIRK of order 5, like adrift's KenCarp4; gradients by its
checkpointed reverse mode).

The same models, spans, initial states, references and tolerance ladder
(atol = rtol times each problem's factor) as the Rust bench, which reads
what this writes (tests/benches/work_precision_python.json) and prints
adrift's time at equal accuracy beside each of these runs. The braking
car's brake ramp has kinks at 0.5 s and 0.8 s, where adrift restarts:
cvodes is restarted there too (three chained integrators) and diffrax is
given them as `jump_ts`. The gradient is that of the weighted final state
(weights 1/|reference|, floored at 1e-6 of the largest) to every rate
constant (for the car: to its 11 parameters).

Not part of CI or `cargo test`. To run it (about ten minutes):

    python3 -m venv /tmp/adrift-compare
    /tmp/adrift-compare/bin/pip install "jax[cpu]" diffrax casadi
    /tmp/adrift-compare/bin/python tests/benches/work_precision_compare.py
"""

import json
import math
import os
import statistics
import time

RTOLS = [1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10]
FLOOR = 1e-6
G = 9.81

# ---- The problems (as tests/src/bari.rs and tests/src/braking.rs).


def rober(y, k, lib):
    a = k[0] * y[0]
    b = k[2] * y[1] * y[2]
    c = k[1] * y[1] * y[1]
    return [-a + b, a - b - c, c]


def vdp(x, mu, lib):
    return [x[1], mu[0] * (1.0 - x[0] * x[0]) * x[1] - x[0]]


def hires(y, k, lib):
    r = k[1] * y[5] * y[7]
    return [
        -k[0] * y[0] + 0.43 * y[1] + 8.32 * y[2] + 0.0007,
        k[0] * y[0] - 8.75 * y[1],
        -10.03 * y[2] + 0.43 * y[3] + 0.035 * y[4],
        8.32 * y[1] + k[0] * y[2] - 1.12 * y[3],
        -1.745 * y[4] + 0.43 * y[5] + 0.43 * y[6],
        -r + 0.69 * y[3] + k[0] * y[4] - 0.43 * y[5] + 0.69 * y[6],
        r - k[2] * y[6],
        -r + k[2] * y[6],
    ]


def pollu(y, k, lib):
    r = [k[0] * y[0], k[1] * y[1] * y[3], k[2] * y[4] * y[1], k[3] * y[6], k[4] * y[6],
         k[5] * y[6] * y[5], k[6] * y[8], k[7] * y[8] * y[5], k[8] * y[10] * y[1],
         k[9] * y[10] * y[0], k[10] * y[12], k[11] * y[9] * y[1], k[12] * y[13],
         k[13] * y[0] * y[5], k[14] * y[2], k[15] * y[3], k[16] * y[3], k[17] * y[15],
         k[18] * y[15], k[19] * y[16] * y[5], k[20] * y[18], k[21] * y[18],
         k[22] * y[0] * y[3], k[23] * y[18] * y[0], k[24] * y[19]]
    return [
        -r[0] - r[9] - r[13] - r[22] - r[23] + r[1] + r[2] + r[8] + r[10] + r[11] + r[21] + r[24],
        -r[1] - r[2] - r[8] - r[11] + r[0] + r[20],
        -r[14] + r[0] + r[16] + r[18] + r[21],
        -r[1] - r[15] - r[16] - r[22] + r[14],
        -r[2] + r[3] + r[3] + r[5] + r[6] + r[12] + r[19],
        -r[5] - r[7] - r[13] - r[19] + r[2] + r[17] + r[17],
        -r[3] - r[4] - r[5] + r[12],
        r[3] + r[4] + r[5] + r[6],
        -r[6] - r[7],
        -r[11] + r[6] + r[8],
        -r[8] - r[9] + r[7] + r[10],
        r[8],
        -r[10] + r[9],
        -r[12] + r[11],
        r[13],
        -r[17] - r[18] + r[15],
        -r[19],
        r[19],
        -r[20] - r[21] - r[23] + r[22] + r[24],
        -r[24] + r[23],
    ]


A_CG, B_CG = 1.2, 1.5


def braking_segment(demand):
    """The braking car with the brake demand of one segment of the ramp."""
    def f(x, p, lib):
        mass, inertia, radius, b, c, mu, h, lag, torque, balance = (p[i] for i in range(10))
        l = A_CG + B_CG
        u = x[0]
        fz_f = mass * G * B_CG / l + x[4]
        fz_r = mass * G * A_CG / l - x[4]
        slip_f = (x[2] * radius - u) / u
        slip_r = (x[3] * radius - u) / u
        fx_f = mu * fz_f * lib.sin(c * lib.arctan(b * slip_f))
        fx_r = mu * fz_r * lib.sin(c * lib.arctan(b * slip_r))
        d = demand * torque
        transfer = -(fx_f + fx_r) * h / l
        return [(fx_f + fx_r) / mass, u, (-fx_f * radius - d * balance) / inertia,
                (-fx_r * radius - d * (1.0 - balance)) / inertia, (transfer - x[4]) / lag]
    return f


CAR = [1500.0, 2.4, 0.31, 12.0, 1.65, 1.0, 0.55, 0.1, 2000.0, 0.65]
W0 = 25.0 / 0.31

PROBLEMS = [
    {"name": "Robertson", "rhs": rober, "t1": 1e11, "x0": [1.0, 0.0, 0.0], "p": [0.04, 3e7, 1e4],
     "ref": [2.083340149701255e-8, 8.333360770334713e-14, 0.999999979166505], "atol": 1e-14},
    {"name": "Van der Pol μ = 1e3", "rhs": vdp, "t1": 2000.0, "x0": [2.0, 0.0], "p": [1000.0],
     "ref": [1.706167732170483, -0.8928097010247975e-3], "atol": 1e-3},
    {"name": "HIRES", "rhs": hires, "t1": 321.8122, "x0": [1, 0, 0, 0, 0, 0, 0, 0.0057],
     "p": [1.71, 280.0, 1.81],
     "ref": [0.7371312573325668e-3, 0.1442485726316185e-3, 0.5888729740967575e-4,
             0.1175651343283149e-2, 0.2386356198831331e-2, 0.6238968252742796e-2,
             0.2849998395185769e-2, 0.2850001604814231e-2], "atol": 1e-4},
    {"name": "Pollution", "rhs": pollu, "t1": 60.0,
     "x0": [0, 0.2, 0, 0.04, 0, 0, 0.1, 0.3, 0.01, 0, 0, 0, 0, 0, 0, 0, 0.007, 0, 0, 0],
     "p": [0.35, 26.6, 1.23e4, 8.6e-4, 8.2e-4, 1.5e4, 1.3e-4, 2.4e4, 1.65e4, 9e3, 0.022, 1.2e4,
           1.88, 1.63e4, 4.8e6, 3.5e-4, 0.0175, 1e8, 4.44e11, 1240.0, 2.1, 5.78, 0.0474, 1780.0,
           3.12],
     "ref": [0.5646255480022769e-1, 0.1342484130422339, 0.4139734331099427e-8,
             0.5523140207484359e-2, 0.2018977262302196e-6, 0.1464541863493966e-6,
             0.7784249118997964e-1, 0.3245075353396018, 0.7494013383880406e-2,
             0.1622293157301561e-7, 0.1135863833257075e-7, 0.2230505975721359e-2,
             0.2087162882798630e-3, 0.1396921016840158e-4, 0.8964884856898295e-2,
             0.4352846369330103e-17, 0.6899219696263405e-2, 0.1007803037365946e-3,
             0.1772146513969984e-5, 0.5682943292316392e-4], "atol": 1e-3},
    # The braking car's reference is adrift's own Dopri5 at rtol 1e-13 (the
    # Rust bench computes it; this uses its printed value, filled in below).
    {"name": "braking car", "segments": [(0.0, 0.5, None), (0.5, 0.8, "ramp"), (0.8, 3.0, 1.0)],
     "t1": 3.0, "x0": [25.0, 0.0, W0, W0, 0.0], "p": CAR, "ref": None, "atol": 1e-2},
]


def error(x, ref):
    scale = max(abs(v) for v in ref) * FLOOR
    return max(abs(a - b) / max(abs(b), scale) for a, b in zip(x, ref))


def weights(ref):
    scale = max(abs(v) for v in ref) * FLOOR
    return [1.0 / max(abs(v), scale) for v in ref]


def timed(f, budget=1.0, most=20):
    f()
    times = []
    start = time.perf_counter()
    while len(times) < 3 or (time.perf_counter() - start < budget and len(times) < most):
        t0 = time.perf_counter()
        f()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


# ---- CasADi cvodes.

def casadi_runs(pr, rtol):
    import casadi as ca
    n, k = len(pr["x0"]), len(pr["p"])
    x = ca.SX.sym("x", n)
    p = ca.SX.sym("p", k)
    opts = {"abstol": rtol * pr["atol"], "reltol": rtol, "max_num_steps": 200000}
    P = ca.MX.sym("P", k)
    if "segments" in pr:
        xs = ca.DM(pr["x0"])
        xs = ca.MX(xs)
        for i, (a, b, d) in enumerate(pr["segments"]):
            t = ca.SX.sym("t")
            demand = 0.0 if d is None else (1.0 if d == 1.0 else (t - 0.5) / 0.3)
            ode = ca.vertcat(*braking_segment(demand)(x, p, ca), 1.0)
            xa = ca.vertcat(x, t)
            F = ca.integrator(f"F{i}", "cvodes", {"x": xa, "p": p, "ode": ode}, 0.0, b - a, opts)
            out = F(x0=ca.vertcat(xs, a), p=P)["xf"]
            xs = out[:n]
        xf = xs
    else:
        ode = ca.vertcat(*pr["rhs"](x, p, ca))
        F = ca.integrator("F", "cvodes", {"x": x, "p": p, "ode": ode}, 0.0, pr["t1"], opts)
        xf = F(x0=ca.DM(pr["x0"]), p=P)["xf"]
    w = ca.DM(weights(pr["ref"]))
    y = ca.dot(w, xf)
    primal = ca.Function("primal", [P], [xf])
    grad = ca.Function("grad", [P], [ca.gradient(y, P)])
    p0 = ca.DM(pr["p"])
    xv = [float(v) for v in ca.DM(primal(p0)).full().ravel()]
    tp = timed(lambda: primal(p0))
    tg = timed(lambda: grad(p0))
    return {"error": error(xv, pr["ref"]), "primal_s": tp, "gradient_s": tg}


# ---- diffrax Kvaerno5.

def diffrax_runs(pr, rtol):
    import jax
    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp
    import diffrax

    if "segments" in pr:
        def f(t, x, p):
            d = jnp.clip((t - 0.5) / 0.3, 0.0, 1.0)
            return jnp.stack(braking_segment(d)(x, p, jnp))
        jumps = [0.5, 0.8]
    else:
        def f(t, x, p):
            return jnp.stack(pr["rhs"](x, p, jnp))
        jumps = None
    w = jnp.array(weights(pr["ref"]))

    def solve(p):
        return diffrax.diffeqsolve(
            diffrax.ODETerm(f), diffrax.Kvaerno5(), t0=0.0, t1=pr["t1"], dt0=None,
            y0=jnp.array(pr["x0"], dtype=jnp.float64), args=p,
            stepsize_controller=diffrax.PIDController(
                rtol=rtol, atol=rtol * pr["atol"], jump_ts=jumps),
            saveat=diffrax.SaveAt(t1=True), max_steps=200_000,
            adjoint=diffrax.RecursiveCheckpointAdjoint()).ys[-1]

    p0 = jnp.array(pr["p"], dtype=jnp.float64)
    primal = jax.jit(solve)
    grad = jax.jit(jax.grad(lambda p: jnp.dot(w, solve(p))))
    xv = [float(v) for v in primal(p0)]
    if not all(math.isfinite(v) for v in xv):
        return None
    tp = timed(lambda: jax.block_until_ready(primal(p0)))
    tg = timed(lambda: jax.block_until_ready(grad(p0)))
    return {"error": error(xv, pr["ref"]), "primal_s": tp, "gradient_s": tg}


def main():
    here = os.path.dirname(os.path.abspath(__file__))
    # The braking car's reference, as the Rust bench computed it.
    ref_path = os.path.join(here, "work_precision_car_reference.json")
    with open(ref_path) as fh:
        PROBLEMS[-1]["ref"] = json.load(fh)
    out = {"machine": f"{time.strftime('%Y-%m-%d')}, {os.cpu_count()} cores", "runs": []}
    for pr in PROBLEMS:
        for tool, fn in [("CasADi cvodes", casadi_runs), ("diffrax Kvaerno5", diffrax_runs)]:
            for rtol in RTOLS:
                try:
                    r = fn(pr, rtol)
                except Exception as e:  # a run the tool cannot take at this tolerance
                    print(f"{pr['name']:22} {tool:18} rtol {rtol:.0e}: failed ({type(e).__name__})")
                    continue
                if r is None:
                    print(f"{pr['name']:22} {tool:18} rtol {rtol:.0e}: non-finite")
                    continue
                r.update(problem=pr["name"], tool=tool, rtol=rtol)
                out["runs"].append(r)
                print(f"{pr['name']:22} {tool:18} rtol {rtol:.0e}: error {r['error']:.1e} "
                      f"primal {r['primal_s'] * 1e3:8.3f} ms gradient {r['gradient_s'] * 1e3:8.3f} ms")
    path = os.path.join(here, "work_precision_python.json")
    with open(path, "w") as fh:
        json.dump(out, fh, indent=1)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
