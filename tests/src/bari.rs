//! Stiff problems of the Bari test set (Mazzia & Magherini, *Test Set for
//! IVP Solvers*, archimede.uniba.it/~testset), as users write models: a
//! `#[differentiable]` function of the state and its rate constants, and
//! `rhs!`. The reference final states are the test set's own (`solut`:
//! RADAU5 at rtol = atol = 1.1e-18 in extended precision),
//! copied here with the problems' initial values and spans. The rate
//! constants are the parameters, so that every problem also has a
//! gradient to take.

// The references keep the test set's digits as published.
#![allow(clippy::excessive_precision)]

use adrift::{differentiable, rhs};

/// One problem: its span, initial state, parameters, reference final
/// state, and the absolute tolerance its components need (relative to
/// `rtol`: the test set's runs use atol = rtol, Robertson's a tiny one).
pub struct Case<const N: usize, P> {
    pub name: &'static str,
    pub span: (f64, f64),
    pub x0: [f64; N],
    pub p: P,
    pub reference: [f64; N],
    pub atol_per_rtol: f64,
}

/// The error of a final state: the largest component error relative to
/// the reference, with components below `floor` times the largest one
/// measured against that floor (Pollution's O1D is 4e-18).
pub fn error<const N: usize>(x: &[f64; N], reference: &[f64; N], floor: f64) -> f64 {
    let scale = reference.iter().fold(0.0_f64, |m, v| m.max(v.abs())) * floor;
    (0..N).fold(0.0_f64, |m, i| {
        m.max((x[i] - reference[i]).abs() / reference[i].abs().max(scale))
    })
}

// ---- ROBER: Robertson's chemical kinetics.

#[differentiable]
pub fn rober(_t: f64, y: [f64; 3], k: &[f64; 3]) -> [f64; 3] {
    let a = k[0] * y[0];
    let b = k[2] * y[1] * y[2];
    let c = k[1] * y[1] * y[1];
    [-a + b, a - b - c, c]
}
rhs!(pub Rober = rober; 3, [f64; 3]);

pub fn robertson() -> Case<3, [f64; 3]> {
    Case {
        name: "Robertson",
        span: (0.0, 1e11),
        x0: [1.0, 0.0, 0.0],
        p: [0.04, 3e7, 1e4],
        reference: [
            2.083340149701255e-8,
            8.333360770334713e-14,
            0.999_999_979_166_505,
        ],
        atol_per_rtol: 1e-14,
    }
}

// ---- VDPOL: Van der Pol in classical form, `x″ − μ(1 − x²)x′ + x = 0`.

#[differentiable]
pub fn vdp(_t: f64, x: [f64; 2], mu: &f64) -> [f64; 2] {
    [x[1], mu * (1.0 - x[0] * x[0]) * x[1] - x[0]]
}
rhs!(pub Vdp = vdp; 2, f64);

/// VDPOL (ε = 1e-6, t = 2) is this at μ = 1000 and t = 2000, with `x′`
/// scaled by 1/μ.
pub fn van_der_pol() -> Case<2, f64> {
    Case {
        name: "Van der Pol μ = 1e3",
        span: (0.0, 2000.0),
        x0: [2.0, 0.0],
        p: 1000.0,
        reference: [1.706167732170483, -0.8928097010247975e-3],
        atol_per_rtol: 1e-3,
    }
}

// ---- HIRES: plant physiology, 8 species.

#[differentiable]
pub fn hires(_t: f64, y: [f64; 8], k: &[f64; 3]) -> [f64; 8] {
    // k: the rates 1.71, 280 and 1.81 of the test set's equations.
    let r = k[1] * y[5] * y[7];
    [
        -k[0] * y[0] + 0.43 * y[1] + 8.32 * y[2] + 0.0007,
        k[0] * y[0] - 8.75 * y[1],
        -10.03 * y[2] + 0.43 * y[3] + 0.035 * y[4],
        8.32 * y[1] + k[0] * y[2] - 1.12 * y[3],
        -1.745 * y[4] + 0.43 * y[5] + 0.43 * y[6],
        -r + 0.69 * y[3] + k[0] * y[4] - 0.43 * y[5] + 0.69 * y[6],
        r - k[2] * y[6],
        -r + k[2] * y[6],
    ]
}
rhs!(pub Hires = hires; 8, [f64; 3]);

pub fn hires_problem() -> Case<8, [f64; 3]> {
    Case {
        name: "HIRES",
        span: (0.0, 321.8122),
        x0: [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0057],
        p: [1.71, 280.0, 1.81],
        reference: [
            0.7371312573325668e-3,
            0.1442485726316185e-3,
            0.5888729740967575e-4,
            0.1175651343283149e-2,
            0.2386356198831331e-2,
            0.6238968252742796e-2,
            0.2849998395185769e-2,
            0.2850001604814231e-2,
        ],
        atol_per_rtol: 1e-4,
    }
}

// ---- POLLU: the chemical part of an air pollution model, 20 species and
// 25 reactions (Verwer 1994).

#[differentiable]
pub fn pollu(_t: f64, y: [f64; 20], k: &[f64; 25]) -> [f64; 20] {
    let r = [
        k[0] * y[0],
        k[1] * y[1] * y[3],
        k[2] * y[4] * y[1],
        k[3] * y[6],
        k[4] * y[6],
        k[5] * y[6] * y[5],
        k[6] * y[8],
        k[7] * y[8] * y[5],
        k[8] * y[10] * y[1],
        k[9] * y[10] * y[0],
        k[10] * y[12],
        k[11] * y[9] * y[1],
        k[12] * y[13],
        k[13] * y[0] * y[5],
        k[14] * y[2],
        k[15] * y[3],
        k[16] * y[3],
        k[17] * y[15],
        k[18] * y[15],
        k[19] * y[16] * y[5],
        k[20] * y[18],
        k[21] * y[18],
        k[22] * y[0] * y[3],
        k[23] * y[18] * y[0],
        k[24] * y[19],
    ];
    [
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
}
rhs!(pub Pollu = pollu; 20, [f64; 25]);

pub fn pollution() -> Case<20, [f64; 25]> {
    let mut x0 = [0.0; 20];
    for (i, v) in [
        (1, 0.2),
        (3, 0.04),
        (6, 0.1),
        (7, 0.3),
        (8, 0.01),
        (16, 0.007),
    ] {
        x0[i] = v;
    }
    Case {
        name: "Pollution",
        span: (0.0, 60.0),
        x0,
        p: [
            0.35, 26.6, 1.23e4, 8.6e-4, 8.2e-4, 1.5e4, 1.3e-4, 2.4e4, 1.65e4, 9e3, 0.022, 1.2e4,
            1.88, 1.63e4, 4.8e6, 3.5e-4, 0.0175, 1e8, 4.44e11, 1240.0, 2.1, 5.78, 0.0474, 1780.0,
            3.12,
        ],
        reference: [
            0.5646255480022769e-1,
            0.1342484130422339,
            0.4139734331099427e-8,
            0.5523140207484359e-2,
            0.2018977262302196e-6,
            0.1464541863493966e-6,
            0.7784249118997964e-1,
            0.3245075353396018,
            0.7494013383880406e-2,
            0.1622293157301561e-7,
            0.1135863833257075e-7,
            0.2230505975721359e-2,
            0.2087162882798630e-3,
            0.1396921016840158e-4,
            0.8964884856898295e-2,
            0.4352846369330103e-17,
            0.6899219696263405e-2,
            0.1007803037365946e-3,
            0.1772146513969984e-5,
            0.5682943292316392e-4,
        ],
        atol_per_rtol: 1e-3,
    }
}
