//! Methods: `#[differentiable]` on `&self` and `self` methods, on associated
//! functions and on whole `impl` blocks; calls `t.fy(..)`, `self.fy(..)`,
//! `Tyre::fy(&t, ..)` and `Self::new(..)` from other differentiable code.
//! Each under finite differences, the dot-product identity and bit-equal
//! primals (the corpus), plus the public method companions directly.

use adrift::{Tangent, differentiable};
use adrift_tests::corpus;
use proptest::prelude::*;

/// A magic-formula tyre as its coefficients, the way an engineer writes it.
#[derive(Clone, Copy, Debug, PartialEq, Tangent)]
pub struct Tyre {
    pub b: f64,
    pub c: f64,
    pub d: f64,
    pub e: f64,
}

impl Tyre {
    /// Per-method annotation, `&self`.
    #[differentiable]
    pub fn fy(&self, alpha: f64, fz: f64) -> f64 {
        let x = self.b * alpha;
        fz * self.d * (self.c * (x - self.e * (x - x.atan())).atan()).sin()
    }

    /// `self` by value (a `Copy` type).
    #[differentiable]
    pub fn stiffness(self, fz: f64) -> f64 {
        self.b * self.c * self.d * fz
    }

    /// A method calling methods of `self`, both ways.
    #[differentiable]
    pub fn blended(&self, alpha: f64) -> f64 {
        let k = self.stiffness(1.0);
        0.5 * self.fy(alpha, 3000.0) + 0.5 * Self::fy(self, alpha, 3500.0) + 1e-3 * k * alpha
    }

    /// Only `alpha` gets a slot: the tyre is a constant of the public
    /// companions, but callers still differentiate through it.
    #[differentiable(wrt(alpha))]
    pub fn slope(&self, alpha: f64) -> f64 {
        self.d * (self.b * alpha).atan()
    }
}

/// A wheel with a passive flag, and an annotated `impl` block: every
/// function in it is differentiable, also the associated ones.
#[derive(Clone, Copy, Debug, PartialEq, Tangent)]
pub struct Wheel {
    pub tyre: Tyre,
    pub load: f64,
    pub steered: bool,
}

#[differentiable]
impl Wheel {
    pub fn new(tyre: Tyre, load: f64, steered: bool) -> Self {
        Wheel {
            tyre,
            load,
            steered,
        }
    }

    pub fn force(&self, alpha: f64, delta: f64) -> f64 {
        let a = if self.steered { alpha - delta } else { alpha };
        self.tyre.fy(a, self.load)
    }

    /// The same wheel with its load scaled: a method returning `Self`.
    pub fn loaded(&self, k: f64) -> Self {
        Wheel {
            load: self.load * k,
            ..*self
        }
    }

    /// An associated function without `self`.
    pub fn sum_of(w: [Wheel; 2], alpha: f64) -> f64 {
        w[0].force(alpha, 0.0) + w[1].force(alpha, 0.0)
    }

    /// Not differentiable: opted out of the block's annotation.
    #[differentiable(skip)]
    pub fn describe(&self) -> String {
        format!("wheel at {} N", self.load)
    }
}

pub fn tyre() -> impl Strategy<Value = Tyre> {
    (4.0..12.0f64, 1.2..1.9f64, 0.8..1.2f64, -0.5..0.9f64).prop_map(|(b, c, d, e)| Tyre {
        b,
        c,
        d,
        e,
    })
}

pub fn wheel(steered: bool) -> impl Strategy<Value = Wheel> {
    (tyre(), 2000.0..5000.0f64).prop_map(move |(tyre, load)| Wheel {
        tyre,
        load,
        steered,
    })
}

corpus! {
    method_call(t: Tyre = tyre(), a: f64 = -0.2..0.2, fz: f64 = 2000.0..5000.0) -> f64 {
        t.fy(a, fz)
    }
    by_value_receiver(t: Tyre = tyre(), fz: f64 = 2000.0..5000.0) -> f64 {
        t.stiffness(fz) + Tyre::stiffness(t, 1.0)
    }
    path_call_of_method(t: Tyre = tyre(), a: f64 = -0.2..0.2) -> f64 {
        Tyre::fy(&t, a, 4000.0) * t.slope(a)
    }
    method_calling_methods(t: Tyre = tyre(), a: f64 = -0.2..0.2) -> f64 {
        t.blended(a)
    }
    constant_self_still_differentiated(t: Tyre = tyre(), a: f64 = -0.2..0.2) -> f64 {
        // `slope` has no slot for `self`; this caller still needs d/d t.
        t.slope(a) * t.b
    }
    impl_block(w: Wheel = wheel(true), a: f64 = -0.2..0.2, d: f64 = -0.1..0.1) -> f64 {
        w.force(a, d) + w.loaded(1.5).force(a, 0.0)
    }
    constructor_and_associated(t: Tyre = tyre(), l: f64 = 2000.0..5000.0, a: f64 = -0.2..0.2) -> f64 {
        let front = Wheel::new(t, l, true);
        let rear = Wheel::new(t, 0.8 * l, false);
        Wheel::sum_of([front, rear], a) + front.force(a, 0.05)
    }
    methods_in_a_loop(w: [Wheel; 2] = [wheel(true), wheel(false)], a: f64 = -0.2..0.2) -> f64 {
        let mut s = 0.0;
        for (i, x) in w.iter().enumerate() {
            if x.steered {
                s += x.force(a, 0.01 * i as f64);
            } else {
                s += x.tyre.fy(a, x.load) * 0.5;
            }
        }
        s
    }
    method_on_element(w: [Wheel; 2] = [wheel(true), wheel(false)], a: f64 = -0.2..0.2) -> f64 {
        w[0].tyre.fy(a, w[1].load) - w[1].loaded(0.5).tyre.stiffness(1.0) * a
    }
}

#[test]
fn public_method_companions() {
    let t = Tyre {
        b: 10.0,
        c: 1.9,
        d: 1.0,
        e: 0.97,
    };
    let dt = Tyre {
        b: 1.0,
        c: 0.5,
        d: -0.2,
        e: 0.1,
    };
    let (y, dy) = t.fy_jvp(0.05, 4000.0, &dt, 0.3, 0.0);
    assert_eq!(y.to_bits(), t.fy(0.05, 4000.0).to_bits());
    let (_, (bt, ba, bfz)) = t.fy_vjp(0.05, 4000.0, 1.0);
    // ⟨J·v, 1⟩ = ⟨v, Jᵀ·1⟩
    let rev = bt.dot(&dt) + ba * 0.3 + bfz * 0.0;
    assert!((dy - rev).abs() <= 1e-12 * dy.abs(), "{dy} {rev}");
    // Central differences of the method itself.
    let h = 1e-6;
    let at = |s: f64| {
        let mut p = t;
        p.accumulate(&{
            let mut d = dt;
            d.scale(s);
            d
        });
        p.fy(0.05 + 0.3 * s, 4000.0)
    };
    let fd = (at(h) - at(-h)) / (2.0 * h);
    assert!((dy - fd).abs() < 1e-6 * dy.abs().max(1.0), "{dy} {fd}");
    // By-value receiver: its tangent by value.
    let (_, ds) = t.stiffness_jvp(2.0, dt, 0.0);
    assert_eq!(
        ds,
        (dt.b * t.c * t.d + t.b * dt.c * t.d + t.b * t.c * dt.d) * 2.0
    );
    // `wrt(alpha)`: only alpha's slot.
    let (_, (ba,)) = t.slope_vjp(0.1, 1.0);
    assert!((ba - t.d * t.b / (1.0 + (t.b * 0.1f64).powi(2))).abs() < 1e-15);
    // An annotated impl block: companions of every function in it.
    let w = Wheel::new(t, 3000.0, true);
    let (_, (bw, ba, bd)) = w.force_vjp(0.05, 0.01, 1.0);
    assert_eq!(ba, -bd);
    assert!(bw.load != 0.0);
    let (_, (bk,)): (Wheel, (f64,)) = {
        let (y, (_, bk)) = w.loaded_vjp(
            2.0,
            Wheel {
                load: 1.0,
                ..Wheel::zero()
            },
        );
        (y, (bk,))
    };
    assert_eq!(bk, 3000.0);
    assert_eq!(w.describe(), "wheel at 3000 N");
}

// ---- Found by a newcomer review, each now supported and checked. ----

/// A struct with passive integer and bool fields, read naturally (the index
/// loop over an integer field is the form under test).
#[derive(Clone, Copy, Debug, PartialEq, Tangent)]
pub struct Axle {
    pub fz: f64,
    pub n: usize,
    pub on: bool,
}

const GAINS: [f64; 4] = [1.0, 0.8, 0.6, 0.5];

#[allow(clippy::needless_range_loop)]
#[differentiable]
pub fn passive_reads(a: &Axle, x: f64) -> f64 {
    let mut s = 0.0;
    // `!` of a passive bool, an integer field as an index and as a bound.
    if !a.on {
        s += x;
    }
    let k = a.n;
    // Two integer fields: a typed binding says they are integers.
    let m: usize = a.n + a.n;
    s += GAINS[m / 2] * x;
    for i in 0..a.n {
        s += GAINS[i] * a.fz * x;
    }
    s * GAINS[k] + GAINS[a.n - 1] * x + a.fz * a.n as f64 * 1e-4
}

/// `as f64` of an `f64` field keeps its derivative (the cast's derivative is
/// decided by the field's type, not guessed).
#[allow(clippy::unnecessary_cast)]
#[differentiable]
pub fn cast_of_an_f64_field(a: &Axle, x: f64) -> f64 {
    a.fz as f64 * x.sin()
}

/// `g(*t)` of a `&T` argument passes the value.
#[differentiable]
pub fn by_value(t: Tyre, fz: f64) -> f64 {
    t.d * fz
}

#[differentiable]
pub fn deref_argument(t: &Tyre, fz: f64) -> f64 {
    by_value(*t, fz) + Tyre::stiffness(*t, fz)
}

/// A method named like an f64 intrinsic on a struct argument is the method.
impl Tyre {
    #[differentiable]
    pub fn max(&self, fz: f64) -> f64 {
        self.d * fz
    }
}

#[differentiable]
pub fn intrinsic_named_method(t: &Tyre, fz: f64) -> f64 {
    t.max(fz) + fz.max(1.0)
}

/// Const arguments given at the call.
#[differentiable]
pub fn sum_n<const N: usize>(x: [f64; N]) -> f64 {
    let mut s = 0.0;
    for v in x {
        s += v.sin();
    }
    s
}

#[differentiable]
pub fn turbofish(x: [f64; 3]) -> f64 {
    sum_n::<3>(x) * sum_n::<2>([x[0], x[2]])
}

impl Tyre {
    /// `wrt(self)`: only the receiver gets a slot.
    #[differentiable(wrt(self))]
    pub fn peak(&self, fz: f64) -> f64 {
        self.d * fz * self.c.sin()
    }
}

/// No arguments: nothing to differentiate, but the companions exist.
#[differentiable]
pub fn constant_force() -> f64 {
    1.5
}

fn axle() -> impl Strategy<Value = Axle> {
    (1000.0..5000.0f64, 1usize..4, proptest::bool::ANY).prop_map(|(fz, n, on)| Axle { fz, n, on })
}

corpus! {
    passive_field_reads(a: Axle = axle(), x: f64 = -1.0..1.0) -> f64 {
        passive_reads(&a, x) + cast_of_an_f64_field(&a, x)
    }
    deref_of_a_reference_argument(t: Tyre = tyre(), fz: f64 = 1000.0..5000.0) -> f64 {
        deref_argument(&t, fz)
    }
    method_named_like_an_intrinsic(t: Tyre = tyre(), fz: f64 = 1000.0..5000.0) -> f64 {
        intrinsic_named_method(&t, fz)
    }
    const_arguments_at_the_call(x: [f64; 3] = [-1.0..1.0, -1.0..1.0, -1.0..1.0]) -> f64 {
        turbofish(x)
    }
    wrt_self(t: Tyre = tyre(), fz: f64 = 1000.0..5000.0) -> f64 {
        t.peak(fz) + constant_force()
    }
}

#[test]
fn review_fixes_public_companions() {
    let t = Tyre {
        b: 10.0,
        c: 1.9,
        d: 1.0,
        e: 0.97,
    };
    // `wrt(self)`: the public VJP has the receiver's slot only.
    let (_, (bt,)) = t.peak_vjp(3000.0, 1.0);
    assert_eq!(bt.d, 3000.0 * t.c.sin());
    let (y, ()) = constant_force_vjp(1.0);
    assert_eq!(y, 1.5);
    // The f64 field's cast keeps its derivative: d/d fz of fz·sin(x).
    let a = Axle {
        fz: 2000.0,
        n: 2,
        on: true,
    };
    let (_, (ba, _)) = cast_of_an_f64_field_vjp(&a, 0.3, 1.0);
    assert_eq!(ba.fz, 0.3f64.sin());
}

/// A local state with passive fields, changed in the body.
#[derive(Clone, Copy, Debug, PartialEq, Tangent)]
pub struct Iterate {
    pub v: f64,
    pub steps: usize,
    pub done: bool,
}

#[differentiable]
pub fn passive_writes(x: f64, k: f64) -> f64 {
    let mut s = Iterate {
        v: x,
        steps: 0,
        done: false,
    };
    let n = 2;
    let t = Iterate {
        v: k,
        steps: n + 1,
        done: true,
    };
    while !s.done {
        s.v = (k * s.v).sin() + 0.5 * x;
        s.steps += 1;
        if s.steps >= t.steps {
            s.done = true;
        }
    }
    s.v * t.v + s.steps as f64
}

corpus! {
    passive_field_writes(x: f64 = -1.0..1.0, k: f64 = 0.2..0.9) -> f64 {
        passive_writes(x, k)
    }
}

/// An alias of `f64` passed by value keeps its intrinsics (a method rule
/// for by-reference struct arguments must not take them).
pub type Real = f64;

#[differentiable]
pub fn alias_of_f64(x: Real, k: Real) -> Real {
    x.sin().max(k * 0.1) + k.powi(2)
}

corpus! {
    intrinsics_on_an_f64_alias(x: f64 = -1.0..1.0, k: f64 = 0.5..2.0) -> f64 {
        alias_of_f64(x, k)
    }
}
