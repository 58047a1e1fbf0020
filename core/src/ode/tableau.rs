//! Runge–Kutta methods as data: one engine steps any tableau.
//!
//! A tableau gives the stage coefficients `a`, nodes `c`, weights `b`, and
//! for embedded pairs the error weights `e = b − b̂` (the difference to the
//! embedded lower-order solution). Explicit methods have `a` strictly lower
//! triangular; an ESDIRK (explicit first stage, singly diagonally implicit)
//! adds the same `γ = aᵢᵢ` on the rest of the diagonal, each stage then
//! being an implicit equation ([`implicit`](super) module).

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
    /// The diagonal `γ = aᵢᵢ` of an ESDIRK's implicit stages (`0`: explicit).
    pub gamma: f64,
    /// The interpolant of a step, for outputs and events.
    pub dense: Dense,
}

/// How a step is interpolated.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Dense {
    /// No dense output (the fixed-step methods).
    None,
    /// Dopri5's fourth-order continuous extension ([`DOPRI5_DENSE`]).
    Dopri5,
    /// The cubic Hermite interpolant of the step's end values and slopes
    /// (the first and last stages of an FSAL method), third order.
    Hermite,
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
        gamma: 0.0,
        dense: Dense::None,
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
        gamma: 0.0,
        dense: Dense::None,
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
        gamma: 0.0,
        dense: Dense::None,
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
        gamma: 0.0,
        dense: Dense::Dopri5,
    }
}

/// Kennedy & Carpenter's ESDIRK4(3)6L\[2\]SA, the implicit half of their
/// additive method ARK4(3)6L\[2\]SA ("KenCarp4"; *Appl. Numer. Math.* 44
/// (2003) 139): six stages, five of them implicit with `γ = 1/4`, order 4
/// with an embedded order-3 solution, L-stable and stiffly accurate (the
/// last stage is the new state), all nodes in `[0, 1]`. Digits as in
/// SUNDIALS' `ARKODE_ARK436L2SA_DIRK_6_3_4`; the doctest checks the order
/// conditions and `R(−∞) = 0`, which a mistyped digit would break.
///
/// ```
/// use adrift::ode::tableau::kencarp4;
///
/// let t = kencarp4();
/// let (a, b, c) = (t.a, t.b, t.c);
/// let dot = |u: [f64; 6], v: [f64; 6]| u.iter().zip(&v).map(|(x, y)| x * y).sum::<f64>();
/// let mul = |v: [f64; 6]| std::array::from_fn::<f64, 6, _>(|i| dot(a[i], v));
/// let c2 = c.map(|x| x * x);
/// // Rows sum to c (the diagonal included); order 4 conditions.
/// for i in 0..6 {
///     assert!((a[i].iter().sum::<f64>() - c[i]).abs() < 1e-15);
/// }
/// let conditions = [
///     (b.iter().sum::<f64>(), 1.0),
///     (dot(b, c), 0.5),
///     (dot(b, c2), 1.0 / 3.0),
///     (dot(b, mul(c)), 1.0 / 6.0),
///     (dot(b, c.map(|x| x * x * x)), 0.25),
///     (dot(b, std::array::from_fn(|i| c[i] * mul(c)[i])), 1.0 / 8.0),
///     (dot(b, mul(c2)), 1.0 / 12.0),
///     (dot(b, mul(mul(c))), 1.0 / 24.0),
/// ];
/// for (got, want) in conditions {
///     assert!((got - want).abs() < 1e-14, "{got} vs {want}");
/// }
/// // The embedded solution b̂ = b − e is of order 3.
/// let bh: [f64; 6] = std::array::from_fn(|i| b[i] - t.e.unwrap()[i]);
/// for (got, want) in [(bh.iter().sum::<f64>(), 1.0), (dot(bh, c), 0.5), (dot(bh, c2), 1.0 / 3.0), (dot(bh, mul(c)), 1.0 / 6.0)] {
///     assert!((got - want).abs() < 1e-14, "{got} vs {want}");
/// }
/// // Stiffly accurate, and R(z) = 1 + z bᵀ(I − zA)⁻¹1 → 0 as z → −∞.
/// assert_eq!(a[5], b);
/// let z = -1e12;
/// let mut y = [0.0; 6]; // y = (I − zA)⁻¹ 1, by forward substitution
/// for i in 0..6 {
///     let s: f64 = (0..i).map(|j| a[i][j] * y[j]).sum();
///     y[i] = (1.0 + z * s) / (1.0 - z * a[i][i]);
/// }
/// assert!((1.0 + z * dot(b, y)).abs() < 1e-9);
/// ```
pub fn kencarp4() -> Tableau<6> {
    let g = 0.25;
    let b = [
        82889.0 / 524892.0,
        0.0,
        15625.0 / 83664.0,
        69875.0 / 102672.0,
        -2260.0 / 8211.0,
        g,
    ];
    let a = [
        [0.0; 6],
        [g, g, 0.0, 0.0, 0.0, 0.0],
        [8611.0 / 62500.0, -1743.0 / 31250.0, g, 0.0, 0.0, 0.0],
        [
            5012029.0 / 34652500.0,
            -654441.0 / 2922500.0,
            174375.0 / 388108.0,
            g,
            0.0,
            0.0,
        ],
        [
            15267082809.0 / 155376265600.0,
            -71443401.0 / 120774400.0,
            730878875.0 / 902184768.0,
            2285395.0 / 8070912.0,
            g,
            0.0,
        ],
        b,
    ];
    let b_hat = [
        4586570599.0 / 29645900160.0,
        0.0,
        178811875.0 / 945068544.0,
        814220225.0 / 1159782912.0,
        -3700637.0 / 11593932.0,
        61727.0 / 225920.0,
    ];
    let mut e = [0.0; 6];
    for i in 0..6 {
        e[i] = b[i] - b_hat[i];
    }
    Tableau {
        name: "KenCarp4",
        order: 4,
        a,
        b,
        c: [0.0, 0.5, 83.0 / 250.0, 31.0 / 50.0, 17.0 / 20.0, 1.0],
        e: Some(e),
        // The last stage is the new state, but kₛ = (Yₛ − zₛ)/(hγ) is f
        // there only to Newton's tolerance: each step evaluates its first
        // stage afresh, so the reverse pass, which re-solves a step from its
        // start, computes exactly the forward run's stages.
        fsal: false,
        gamma: g,
        dense: Dense::Hermite,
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
