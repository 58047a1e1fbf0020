//! Explicit Runge–Kutta methods as data: one engine steps any tableau.
//!
//! A tableau gives the stage coefficients `a` (strictly lower triangular),
//! nodes `c`, weights `b`, and for embedded pairs the error weights
//! `e = b − b̂` (the difference to the embedded lower-order solution).

/// A Butcher tableau with `S` stages.
#[derive(Clone, Debug)]
pub struct Tableau<const S: usize> {
    pub name: &'static str,
    /// The order of the propagated solution.
    pub order: u32,
    pub a: [[f64; S]; S],
    pub b: [f64; S],
    pub c: [f64; S],
    /// `b − b̂` for an embedded error estimate (`None`: fixed step only).
    pub e: Option<[f64; S]>,
    /// The last stage is evaluated at the new state (`a[S-1] = b`, `c[S-1] = 1`),
    /// so it is the next step's first stage.
    pub fsal: bool,
}

/// Forward Euler (order 1).
pub fn euler() -> Tableau<1> {
    Tableau {
        name: "Euler",
        order: 1,
        a: [[0.0]],
        b: [1.0],
        c: [0.0],
        e: None,
        fsal: false,
    }
}

/// Heun's method, the explicit trapezoidal rule (order 2).
pub fn heun() -> Tableau<2> {
    Tableau {
        name: "Heun",
        order: 2,
        a: [[0.0, 0.0], [1.0, 0.0]],
        b: [0.5, 0.5],
        c: [0.0, 1.0],
        e: None,
        fsal: false,
    }
}

/// The classical fourth-order Runge–Kutta method.
pub fn rk4() -> Tableau<4> {
    Tableau {
        name: "RK4",
        order: 4,
        a: [
            [0.0, 0.0, 0.0, 0.0],
            [0.5, 0.0, 0.0, 0.0],
            [0.0, 0.5, 0.0, 0.0],
            [0.0, 0.0, 1.0, 0.0],
        ],
        b: [1.0 / 6.0, 1.0 / 3.0, 1.0 / 3.0, 1.0 / 6.0],
        c: [0.0, 0.5, 0.5, 1.0],
        e: None,
        fsal: false,
    }
}

/// Dormand & Prince's 5(4) pair (J. R. Dormand, P. J. Prince, "A family of
/// embedded Runge-Kutta formulae", J. Comp. Appl. Math. 6, 1980), with the
/// coefficients of Hairer, Nørsett & Wanner, *Solving ODEs I*, Table 5.2.
///
/// ```
/// use adrift::ode::tableau::dopri5;
///
/// let t = dopri5();
/// assert_eq!((t.order, t.fsal), (5, true));
/// // Consistency: the weights sum to 1, and each row of `a` sums to its node.
/// assert!((t.b.iter().sum::<f64>() - 1.0).abs() < 1e-15);
/// for (row, c) in t.a.iter().zip(t.c) {
///     assert!((row.iter().sum::<f64>() - c).abs() < 1e-14);
/// }
/// // b̂ sums to 1 as well, so the error weights b − b̂ sum to 0.
/// assert!(t.e.unwrap().iter().sum::<f64>().abs() < 1e-15);
/// // FSAL: the last stage is evaluated at the new state.
/// assert_eq!((t.a[6], t.c[6]), (t.b, 1.0));
/// ```
pub fn dopri5() -> Tableau<7> {
    let a = [
        [0.0; 7],
        [1.0 / 5.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [3.0 / 40.0, 9.0 / 40.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0, 0.0, 0.0, 0.0, 0.0],
        [
            19372.0 / 6561.0,
            -25360.0 / 2187.0,
            64448.0 / 6561.0,
            -212.0 / 729.0,
            0.0,
            0.0,
            0.0,
        ],
        [
            9017.0 / 3168.0,
            -355.0 / 33.0,
            46732.0 / 5247.0,
            49.0 / 176.0,
            -5103.0 / 18656.0,
            0.0,
            0.0,
        ],
        [
            35.0 / 384.0,
            0.0,
            500.0 / 1113.0,
            125.0 / 192.0,
            -2187.0 / 6784.0,
            11.0 / 84.0,
            0.0,
        ],
    ];
    let b = a[6];
    let b_hat = [
        5179.0 / 57600.0,
        0.0,
        7571.0 / 16695.0,
        393.0 / 640.0,
        -92097.0 / 339200.0,
        187.0 / 2100.0,
        1.0 / 40.0,
    ];
    let mut e = [0.0; 7];
    for i in 0..7 {
        e[i] = b[i] - b_hat[i];
    }
    Tableau {
        name: "Dopri5",
        order: 5,
        a,
        b,
        c: [0.0, 1.0 / 5.0, 3.0 / 10.0, 4.0 / 5.0, 8.0 / 9.0, 1.0, 1.0],
        e: Some(e),
        fsal: true,
    }
}

/// The continuous extension of Dopri5 (Hairer's `contd5`): with
/// `r = x₁ − x₀`, `u = h k₁ − r`, `w = r − h k₇ − u` and
/// `z = h Σ dᵢ kᵢ`, `x(t₀ + θh) = x₀ + θ (r + (1−θ)(u + θ (w + (1−θ) z)))`,
/// a fourth-order interpolant.
pub const DOPRI5_DENSE: [f64; 7] = [
    -12715105075.0 / 11282082432.0,
    0.0,
    87487479700.0 / 32700410799.0,
    -10690763975.0 / 1880347072.0,
    701980252875.0 / 199316789632.0,
    -1453857185.0 / 822651844.0,
    69997945.0 / 29380423.0,
];
