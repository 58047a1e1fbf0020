//! Every operator and intrinsic of the rules table, in method and path form,
//! checked against finite differences and by the dot-product identity, with
//! bit-equal primals, over inputs in the intrinsic's smooth domain.

use adrift_tests::corpus;

corpus! {
    neg(x: f64 = -10.0..10.0) -> f64 { -x }
    add(a: f64 = -10.0..10.0, b: f64 = -10.0..10.0) -> f64 { a + b }
    sub(a: f64 = -10.0..10.0, b: f64 = -10.0..10.0) -> f64 { a - b }
    mul(a: f64 = -10.0..10.0, b: f64 = -10.0..10.0) -> f64 { a * b }
    div(a: f64 = -10.0..10.0, b: f64 = 0.5..10.0) -> f64 { a / b }
    literals(x: f64 = -3.0..3.0) -> f64 { 2.0 * x - x / 4.0 + 1.5 - (-x) * 3e-1 }

    sin(x: f64 = -6.0..6.0) -> f64 { x.sin() }
    sin_path(x: f64 = -6.0..6.0) -> f64 { f64::sin(x) }
    cos(x: f64 = -6.0..6.0) -> f64 { x.cos() }
    cos_path(x: f64 = -6.0..6.0) -> f64 { f64::cos(x) }
    tan(x: f64 = -1.3..1.3) -> f64 { x.tan() }
    tan_path(x: f64 = -1.3..1.3) -> f64 { f64::tan(x) }
    asin(x: f64 = -0.9..0.9) -> f64 { x.asin() }
    asin_path(x: f64 = -0.9..0.9) -> f64 { f64::asin(x) }
    acos(x: f64 = -0.9..0.9) -> f64 { x.acos() }
    acos_path(x: f64 = -0.9..0.9) -> f64 { f64::acos(x) }
    atan(x: f64 = -5.0..5.0) -> f64 { x.atan() }
    atan_path(x: f64 = -5.0..5.0) -> f64 { f64::atan(x) }
    atan2(y: f64 = -3.0..3.0, x: f64 = -3.0..3.0) -> f64 { (y + 3.5).atan2(x) }
    atan2_path(y: f64 = -3.0..3.0, x: f64 = 0.2..3.0) -> f64 { f64::atan2(y, x) }
    sinh(x: f64 = -3.0..3.0) -> f64 { x.sinh() }
    sinh_path(x: f64 = -3.0..3.0) -> f64 { f64::sinh(x) }
    cosh(x: f64 = -3.0..3.0) -> f64 { x.cosh() }
    cosh_path(x: f64 = -3.0..3.0) -> f64 { f64::cosh(x) }
    tanh(x: f64 = -3.0..3.0) -> f64 { x.tanh() }
    tanh_path(x: f64 = -3.0..3.0) -> f64 { f64::tanh(x) }
    asinh(x: f64 = -5.0..5.0) -> f64 { x.asinh() }
    asinh_path(x: f64 = -5.0..5.0) -> f64 { f64::asinh(x) }
    acosh(x: f64 = 1.1..6.0) -> f64 { x.acosh() }
    acosh_path(x: f64 = 1.1..6.0) -> f64 { f64::acosh(x) }
    atanh(x: f64 = -0.9..0.9) -> f64 { x.atanh() }
    atanh_path(x: f64 = -0.9..0.9) -> f64 { f64::atanh(x) }
    exp(x: f64 = -5.0..5.0) -> f64 { x.exp() }
    exp_path(x: f64 = -5.0..5.0) -> f64 { f64::exp(x) }
    exp2(x: f64 = -5.0..5.0) -> f64 { x.exp2() }
    exp2_path(x: f64 = -5.0..5.0) -> f64 { f64::exp2(x) }
    exp_m1(x: f64 = -3.0..3.0) -> f64 { x.exp_m1() }
    exp_m1_path(x: f64 = -3.0..3.0) -> f64 { f64::exp_m1(x) }
    ln(x: f64 = 0.2..20.0) -> f64 { x.ln() }
    ln_path(x: f64 = 0.2..20.0) -> f64 { f64::ln(x) }
    ln_1p(x: f64 = -0.8..10.0) -> f64 { x.ln_1p() }
    ln_1p_path(x: f64 = -0.8..10.0) -> f64 { f64::ln_1p(x) }
    log10(x: f64 = 0.2..20.0) -> f64 { x.log10() }
    log10_path(x: f64 = 0.2..20.0) -> f64 { f64::log10(x) }
    log2(x: f64 = 0.2..20.0) -> f64 { x.log2() }
    log2_path(x: f64 = 0.2..20.0) -> f64 { f64::log2(x) }
    log(x: f64 = 0.2..20.0, b: f64 = 1.5..10.0) -> f64 { x.log(b) }
    log_path(x: f64 = 0.2..20.0, b: f64 = 0.1..0.7) -> f64 { f64::log(x, b) }
    sqrt(x: f64 = 0.1..20.0) -> f64 { x.sqrt() }
    sqrt_path(x: f64 = 0.1..20.0) -> f64 { f64::sqrt(x) }
    cbrt(x: f64 = 0.1..20.0) -> f64 { x.cbrt() - (-x).cbrt() }
    cbrt_path(x: f64 = 0.1..20.0) -> f64 { f64::cbrt(x) }
    powi(x: f64 = -3.0..3.0) -> f64 { x.powi(3) + x.powi(2) - x.powi(1) }
    powi_negative(x: f64 = 0.3..3.0) -> f64 { x.powi(-2) }
    powi_path(x: f64 = -3.0..3.0) -> f64 { f64::powi(x, 4) }
    powf(x: f64 = 0.2..5.0, e: f64 = -2.0..2.0) -> f64 { x.powf(e) }
    powf_path(x: f64 = 0.2..5.0, e: f64 = -2.0..2.0) -> f64 { f64::powf(x, e) }
    powf_const_base(e: f64 = -2.0..2.0) -> f64 { f64::powf(2.0, e) + 3.0_f64.powf(e) }
    hypot(a: f64 = -5.0..5.0, b: f64 = 0.5..5.0) -> f64 { a.hypot(b) }
    hypot_path(a: f64 = 0.5..5.0, b: f64 = -5.0..5.0) -> f64 { f64::hypot(a, b) }
    abs(x: f64 = 0.1..5.0) -> f64 { x.abs() + (-x).abs() * 2.0 }
    abs_path(x: f64 = -5.0..-0.1) -> f64 { f64::abs(x) }
    signum(x: f64 = -5.0..5.0) -> f64 { x.signum() * x }
    signum_path(x: f64 = -5.0..5.0) -> f64 { f64::signum(x) + x }
    // Kinks are kept out of the FD stencil: the smaller argument comes from
    // the lower range, and both argument positions are exercised.
    min(a: f64 = -5.0..-0.1, b: f64 = 0.1..5.0) -> f64 { a.min(b) + 2.0 * b.min(a) }
    min_path(a: f64 = -5.0..-0.1, b: f64 = 0.1..5.0) -> f64 { f64::min(a, b) + 2.0 * f64::min(b, a) }
    max(a: f64 = -5.0..-0.1, b: f64 = 0.1..5.0) -> f64 { a.max(b) + 2.0 * b.max(a) }
    max_path(a: f64 = -5.0..-0.1, b: f64 = 0.1..5.0) -> f64 { f64::max(a, b) + 2.0 * f64::max(b, a) }
    mul_add(a: f64 = -5.0..5.0, b: f64 = -5.0..5.0, c: f64 = -5.0..5.0) -> f64 { a.mul_add(b, c) }
    mul_add_path(a: f64 = -5.0..5.0, b: f64 = -5.0..5.0, c: f64 = -5.0..5.0) -> f64 { f64::mul_add(a, b, c) }
    recip(x: f64 = 0.3..5.0) -> f64 { x.recip() }
    recip_path(x: f64 = 0.3..5.0) -> f64 { f64::recip(x) }
    to_degrees(x: f64 = -5.0..5.0) -> f64 { x.to_degrees() }
    to_radians(x: f64 = -300.0..300.0) -> f64 { f64::to_radians(x) }
    sin_cos(x: f64 = -6.0..6.0) -> (f64, f64) { x.sin_cos() }
    sin_cos_path(x: f64 = -6.0..6.0) -> f64 { let (s, c) = f64::sin_cos(x); s * c }
}

// Piecewise-constant and remainder intrinsics, inside one piece (the FD
// stencil never crosses a jump): the step itself carries no derivative,
// the dividend slope 1, the divisor minus the integer quotient.
corpus! {
    floor(x: f64 = 2.1..2.9) -> f64 { x * x.floor() }
    floor_path(x: f64 = -2.9..-2.1) -> f64 { x * f64::floor(x) }
    ceil(x: f64 = 2.1..2.9) -> f64 { x * x.ceil() }
    ceil_path(x: f64 = -2.9..-2.1) -> f64 { x * f64::ceil(x) }
    round(x: f64 = 2.6..3.4) -> f64 { x * x.round() }
    round_path(x: f64 = -3.4..-2.6) -> f64 { x * f64::round(x) }
    round_ties_even(x: f64 = 2.6..3.4) -> f64 { x * x.round_ties_even() }
    trunc(x: f64 = 2.1..2.9) -> f64 { x * x.trunc() }
    trunc_path(x: f64 = -2.9..-2.1) -> f64 { x * f64::trunc(x) }
    fract(x: f64 = 2.1..2.9) -> f64 { x * x.fract() }
    fract_path(x: f64 = -2.9..-2.1) -> f64 { x * f64::fract(x) }
    rem(a: f64 = 7.1..7.9, b: f64 = 2.1..2.3) -> f64 { a % b }
    rem_negative(a: f64 = -7.9..-7.1, b: f64 = 2.1..2.3) -> f64 { a % b + (a * b) % 20.0 }
    rem_euclid(a: f64 = -7.9..-7.1, b: f64 = 2.1..2.3) -> f64 { a.rem_euclid(b) }
    rem_euclid_path(a: f64 = 7.1..7.9, b: f64 = 2.1..2.3) -> f64 { f64::rem_euclid(a, b) * a }
    copysign(a: f64 = 0.5..3.0, b: f64 = -3.0..-0.5) -> f64 { a.copysign(b) + (-a).copysign(-b) * 2.0 + b.copysign(a) }
    copysign_path(a: f64 = -3.0..-0.5, b: f64 = -3.0..-0.5) -> f64 { f64::copysign(a, b) * b }
    // Each argument position carries the derivative in turn.
    clamp_inside(x: f64 = -0.9..0.9, lo: f64 = -3.0..-1.0, hi: f64 = 1.0..3.0) -> f64 { x.clamp(lo, hi) * hi }
    clamp_below(x: f64 = -9.0..-4.0, lo: f64 = -3.0..-1.0, hi: f64 = 1.0..3.0) -> f64 { x.clamp(lo, hi) * x }
    clamp_above(x: f64 = 4.0..9.0, lo: f64 = -3.0..-1.0, hi: f64 = 1.0..3.0) -> f64 { f64::clamp(x, lo, hi) * lo }
    clamp_constant_bounds(x: f64 = -2.0..2.0) -> f64 { x.clamp(-1.5, 1.5) + (x * 3.0).clamp(-1.0, 1.0) }
    // `f64::` associated constants and `std::f64::consts` paths are constants.
    f64_constants(x: f64 = -2.0..2.0) -> f64 {
        x * f64::EPSILON * 1e15 + f64::MAX.min(x) + std::f64::consts::PI * x + f64::MIN_POSITIVE
    }
}

/// `%=` on an f64 local, and a lookup-table style index from `floor`.
#[adrift::differentiable]
fn wrap_angle(a: f64, period: f64) -> f64 {
    let mut w = a;
    w %= period;
    w * period
}

#[test]
fn rem_assign_matches_rem() {
    let (a, p) = (7.3, 2.2);
    let (y, (da, dp)) = wrap_angle_vjp(a, p, 1.0);
    assert_eq!(y, wrap_angle(a, p));
    assert_eq!(y, (a % p) * p);
    // d/da = p; d/dp = (a % p) + p·(−trunc(a/p)) = (a % p) − 3p.
    assert!((da - p).abs() < 1e-15);
    assert!((dp - ((a % p) - 3.0 * p)).abs() < 1e-13);
}
