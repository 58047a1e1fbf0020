//! The Magic Formula 6.1 tyre (Pacejka, *Tire and Vehicle Dynamics*, 3rd
//! ed. 2012, §4.3.2, eqs. 4.E1–4.E78): steady-state longitudinal and
//! lateral forces and the aligning moment, under pure and combined slip,
//! with load, camber and inflation-pressure dependence and the scaling
//! factors. Every coefficient is a differentiable parameter (`Mf61` derives
//! `Tangent`), so a tyre can be fitted and a coefficient's influence ranked.
//!
//! Conventions, those of the open-source MFeval (`useMode = 111`), which
//! the reference values in the tests use (each moves some value by more
//! than 1e-9):
//! - no turn slip (every ζ = 1), α* = α, γ* = γ, λ_μV = 0 and A_μ = 1;
//! - ε = 1e-6 in `V'c`, `Bx`, `By` and `K'yα` (with sgn(0) = +1, also in
//!   the sgn(αy) of `Ey`); curvature factors `Ex, Ey, Et, Exα, Eyκ ≤ 1`;
//! - `Dt`, `Bt`, the equivalent slip angles of the combined `Mz` and `s`
//!   from Besselink et al. (2010), (A54)–(A60), as MFeval; `Dr` carries
//!   cos α; `Mz0` and the combined `Mz` use `Fy0` at γ = 0 in their
//!   pneumatic-trail terms, and the combined residual moment has no cos α'.
//! - Left out: turn slip, MFeval's input saturation to the file's ranges,
//!   its low-speed model (below `VXLOW`), `Mx`, `My` and the transient
//!   (relaxation) part. Inputs are SI: N, rad, m/s, Pa.
//!
//! The sign convention is the `.tir` file's (TYDEX/ISO W axes; `Fz ≥ 0` is
//! the load): α > 0 gives `Fy < 0` with the reference file.

use adrift::{Tangent, differentiable};

/// An MF 6.1 tyre: what the steady-state forces and moments need of a
/// `.tir` file ([`crate::tir`] reads one).
#[derive(Clone, Copy, Debug, PartialEq, Tangent)]
pub struct Mf61 {
    /// `[VERTICAL] FNOMIN`, N.
    pub fnomin: f64,
    /// `[DIMENSION] UNLOADED_RADIUS` (R0), m.
    pub r0: f64,
    /// `[OPERATING_CONDITIONS] NOMPRES`, Pa.
    pub nompres: f64,
    pub scale: Scaling,
    pub long: Longitudinal,
    pub lat: Lateral,
    pub align: Aligning,
}

/// `[SCALING_COEFFICIENTS]` (λ), 1 for an unscaled tyre.
#[derive(Clone, Copy, Debug, PartialEq, Tangent)]
#[allow(missing_docs)]
pub struct Scaling {
    pub lfzo: f64,
    pub lcx: f64,
    pub lmux: f64,
    pub lex: f64,
    pub lkx: f64,
    pub lhx: f64,
    pub lvx: f64,
    pub lcy: f64,
    pub lmuy: f64,
    pub ley: f64,
    pub lky: f64,
    pub lhy: f64,
    pub lvy: f64,
    pub ltr: f64,
    pub lres: f64,
    pub lxal: f64,
    pub lyka: f64,
    pub lvyka: f64,
    pub ls: f64,
    pub lkyc: f64,
    pub lkzc: f64,
}

/// `[LONGITUDINAL_COEFFICIENTS]` used by the steady-state forces.
#[derive(Clone, Copy, Debug, PartialEq, Tangent)]
#[allow(missing_docs)]
pub struct Longitudinal {
    pub pcx1: f64,
    pub pdx1: f64,
    pub pdx2: f64,
    pub pdx3: f64,
    pub pex1: f64,
    pub pex2: f64,
    pub pex3: f64,
    pub pex4: f64,
    pub pkx1: f64,
    pub pkx2: f64,
    pub pkx3: f64,
    pub phx1: f64,
    pub phx2: f64,
    pub pvx1: f64,
    pub pvx2: f64,
    pub ppx1: f64,
    pub ppx2: f64,
    pub ppx3: f64,
    pub ppx4: f64,
    pub rbx1: f64,
    pub rbx2: f64,
    pub rbx3: f64,
    pub rcx1: f64,
    pub rex1: f64,
    pub rex2: f64,
    pub rhx1: f64,
}

/// `[LATERAL_COEFFICIENTS]` used by the steady-state forces.
#[derive(Clone, Copy, Debug, PartialEq, Tangent)]
#[allow(missing_docs)]
pub struct Lateral {
    pub pcy1: f64,
    pub pdy1: f64,
    pub pdy2: f64,
    pub pdy3: f64,
    pub pey1: f64,
    pub pey2: f64,
    pub pey3: f64,
    pub pey4: f64,
    pub pey5: f64,
    pub pky1: f64,
    pub pky2: f64,
    pub pky3: f64,
    pub pky4: f64,
    pub pky5: f64,
    pub pky6: f64,
    pub pky7: f64,
    pub phy1: f64,
    pub phy2: f64,
    pub pvy1: f64,
    pub pvy2: f64,
    pub pvy3: f64,
    pub pvy4: f64,
    pub ppy1: f64,
    pub ppy2: f64,
    pub ppy3: f64,
    pub ppy4: f64,
    pub ppy5: f64,
    pub rby1: f64,
    pub rby2: f64,
    pub rby3: f64,
    pub rby4: f64,
    pub rcy1: f64,
    pub rey1: f64,
    pub rey2: f64,
    pub rhy1: f64,
    pub rhy2: f64,
    pub rvy1: f64,
    pub rvy2: f64,
    pub rvy3: f64,
    pub rvy4: f64,
    pub rvy5: f64,
    pub rvy6: f64,
}

/// `[ALIGNING_COEFFICIENTS]` used by the steady-state moment.
#[derive(Clone, Copy, Debug, PartialEq, Tangent)]
#[allow(missing_docs)]
pub struct Aligning {
    pub qbz1: f64,
    pub qbz2: f64,
    pub qbz3: f64,
    pub qbz4: f64,
    pub qbz5: f64,
    pub qbz9: f64,
    pub qbz10: f64,
    pub qcz1: f64,
    pub qdz1: f64,
    pub qdz2: f64,
    pub qdz3: f64,
    pub qdz4: f64,
    pub qdz6: f64,
    pub qdz7: f64,
    pub qdz8: f64,
    pub qdz9: f64,
    pub qdz10: f64,
    pub qdz11: f64,
    pub qez1: f64,
    pub qez2: f64,
    pub qez3: f64,
    pub qez4: f64,
    pub qez5: f64,
    pub qhz1: f64,
    pub qhz2: f64,
    pub qhz3: f64,
    pub qhz4: f64,
    pub ppz1: f64,
    pub ppz2: f64,
    pub ssz1: f64,
    pub ssz2: f64,
    pub ssz3: f64,
    pub ssz4: f64,
}

/// The operating point: load `fz` (N), longitudinal slip `kappa`, slip
/// angle `alpha` (rad), inclination `gamma` (rad), forward speed `vx`
/// (m/s) and inflation pressure `p` (Pa). All differentiable.
#[derive(Clone, Copy, Debug, PartialEq, Tangent)]
pub struct Point {
    pub fz: f64,
    pub kappa: f64,
    pub alpha: f64,
    pub gamma: f64,
    pub vx: f64,
    pub p: f64,
}

/// The steady-state forces and moment, and their pure-slip values.
#[derive(Clone, Copy, Debug, PartialEq, Tangent)]
pub struct Forces {
    /// Combined slip: longitudinal and lateral force (N), aligning moment (N m).
    pub fx: f64,
    pub fy: f64,
    pub mz: f64,
    /// Pure slip: `fx0` at the point's κ (α ignored), `fy0` at its α (κ
    /// ignored), `mz0` at its α.
    pub fx0: f64,
    pub fy0: f64,
    pub mz0: f64,
}

/// MFeval's ε, in the denominators that could vanish.
const EPS: f64 = 1e-6;

/// sgn with sgn(0) = +1.
#[differentiable(order = 2)]
fn sgn(x: f64) -> f64 {
    if x >= 0.0 { 1.0 } else { -1.0 }
}

/// `min(e, 1)`: the curvature factors' clamp.
#[differentiable(order = 2)]
fn clamp_curvature(e: f64) -> f64 {
    if e > 1.0 { 1.0 } else { e }
}

/// The magic formula `D sin(C atan(B x − E (B x − atan(B x))))`.
#[differentiable(order = 2)]
fn magic(b: f64, c: f64, d: f64, e: f64, x: f64) -> f64 {
    let bx = b * x;
    d * (c * (bx - e * (bx - bx.atan())).atan()).sin()
}

/// The cosine form `cos(C atan(B x − E (B x − atan(B x))))` of the
/// weighting functions.
#[differentiable(order = 2)]
fn weight(b: f64, c: f64, e: f64, x: f64) -> f64 {
    let bx = b * x;
    (c * (bx - e * (bx - bx.atan())).atan()).cos()
}

/// What the pure lateral force computes on its way (Kyα, the shifts and
/// factors that the aligning moment reuses).
#[derive(Clone, Copy, Debug, PartialEq, Tangent)]
pub struct LateralParts {
    pub fy0: f64,
    pub kya: f64,
    pub shy: f64,
    pub svy: f64,
    pub by: f64,
    pub cy: f64,
    pub muy: f64,
}

/// Pure lateral force (4.E19–4.E30) at inclination `gamma`.
#[differentiable(order = 2)]
pub fn lateral_parts(t: &Mf61, q: &Point, gamma: f64) -> LateralParts {
    let (s, c) = (t.scale, t.lat);
    let fz0 = t.fnomin * s.lfzo;
    let dfz = (q.fz - fz0) / fz0;
    let dpi = (q.p - t.nompres) / t.nompres;
    let kya = c.pky1
        * fz0
        * (1.0 + c.ppy1 * dpi)
        * (1.0 - c.pky3 * gamma.abs())
        * (c.pky4
            * (q.fz / fz0 / ((c.pky2 + c.pky5 * gamma * gamma) * (1.0 + c.ppy2 * dpi))).atan())
        .sin()
        * s.lky;
    let kyg0 = q.fz * (c.pky6 + c.pky7 * dfz) * (1.0 + c.ppy5 * dpi) * s.lkyc;
    let svyg = q.fz * (c.pvy3 + c.pvy4 * dfz) * gamma * s.lkyc * s.lmuy;
    let svy = q.fz * (c.pvy1 + c.pvy2 * dfz) * s.lvy * s.lmuy + svyg;
    let kya_eps = kya + EPS * sgn(kya);
    let shy = (c.phy1 + c.phy2 * dfz) * s.lhy + (kyg0 * gamma - svyg) / kya_eps;
    let ay = q.alpha + shy;
    let cy = c.pcy1 * s.lcy;
    let muy = (c.pdy1 + c.pdy2 * dfz)
        * (1.0 + c.ppy3 * dpi + c.ppy4 * dpi * dpi)
        * (1.0 - c.pdy3 * gamma * gamma)
        * s.lmuy;
    let dy = muy * q.fz;
    let ey = clamp_curvature(
        (c.pey1 + c.pey2 * dfz)
            * (1.0 + c.pey5 * gamma * gamma - (c.pey3 + c.pey4 * gamma) * sgn(ay))
            * s.ley,
    );
    let by = kya / (cy * dy + EPS * sgn(dy));
    LateralParts {
        fy0: magic(by, cy, dy, ey, ay) + svy,
        kya,
        shy,
        svy,
        by,
        cy,
        muy,
    }
}

/// The steady-state forces and moment at the point `q` (MF 6.1, combined
/// slip with the pure-slip values).
///
/// ```
/// use adrift_vehicle::mf61::{forces, Point};
/// use adrift_vehicle::tir;
///
/// let tyre = tir::parse(include_str!("../tests/fixtures/mf61/MagicFormula61_Parameters.tir"), "example.tir").unwrap();
/// let q = Point { fz: 6752.0, kappa: 0.0, alpha: 0.02, gamma: 0.0, vx: 16.7, p: 260000.0 };
/// let f = forces(&tyre.mf61, &q);
/// assert!(f.fy < 0.0 && f.mz > 0.0); // the file's sign convention
/// ```
#[differentiable(order = 2)]
pub fn forces(t: &Mf61, q: &Point) -> Forces {
    let s = t.scale;
    let (lo, al) = (t.long, t.align);
    let fz0 = t.fnomin * s.lfzo;
    let dfz = (q.fz - fz0) / fz0;
    let dpi = (q.p - t.nompres) / t.nompres;
    let g = q.gamma;
    // cos α' = Vx / V'c (4.E6a).
    let vsy = q.vx * q.alpha.tan();
    let vc = (q.vx * q.vx + vsy * vsy).sqrt();
    let cos_ap = q.vx / (vc + EPS * sgn(vc));
    let sgn_vx = sgn(q.vx);

    // Pure longitudinal force (4.E9–4.E18).
    let shx = (lo.phx1 + lo.phx2 * dfz) * s.lhx;
    let kx = q.kappa + shx;
    let cx = lo.pcx1 * s.lcx;
    let mux = (lo.pdx1 + lo.pdx2 * dfz)
        * (1.0 + lo.ppx3 * dpi + lo.ppx4 * dpi * dpi)
        * (1.0 - lo.pdx3 * g * g)
        * s.lmux;
    let dx = mux * q.fz;
    let ex = clamp_curvature(
        (lo.pex1 + lo.pex2 * dfz + lo.pex3 * dfz * dfz) * (1.0 - lo.pex4 * sgn(kx)) * s.lex,
    );
    let kxk = q.fz
        * (lo.pkx1 + lo.pkx2 * dfz)
        * (lo.pkx3 * dfz).exp()
        * (1.0 + lo.ppx1 * dpi + lo.ppx2 * dpi * dpi)
        * s.lkx;
    let bx = kxk / (cx * dx + EPS * sgn(dx));
    let svx = q.fz * (lo.pvx1 + lo.pvx2 * dfz) * s.lvx * s.lmux;
    let fx0 = magic(bx, cx, dx, ex, kx) + svx;

    // Pure lateral force, and at γ = 0 for the trail terms.
    let ly = lateral_parts(t, q, g);
    let ly0 = lateral_parts(t, q, 0.0);
    let fy0 = ly.fy0;

    // Pure aligning moment (4.E31–4.E49; Bt, Dt as Besselink 2010).
    let sht = al.qhz1 + al.qhz2 * dfz + (al.qhz3 + al.qhz4 * dfz) * g;
    let at = q.alpha + sht;
    let kya_eps = ly.kya + EPS * sgn(ly.kya);
    let shf = ly.shy + ly.svy / kya_eps;
    let ar = q.alpha + shf;
    let bt = (al.qbz1 + al.qbz2 * dfz + al.qbz3 * dfz * dfz)
        * (1.0 + al.qbz4 * g + al.qbz5 * g.abs())
        * s.lky
        / s.lmuy;
    let ct = al.qcz1;
    let dt = (al.qdz1 + al.qdz2 * dfz)
        * (1.0 - al.ppz1 * dpi)
        * (1.0 + al.qdz3 * g + al.qdz4 * g * g)
        * q.fz
        * (t.r0 / fz0)
        * s.ltr
        * sgn_vx;
    let et = clamp_curvature(
        (al.qez1 + al.qez2 * dfz + al.qez3 * dfz * dfz)
            * (1.0 + (al.qez4 + al.qez5 * g) * std::f64::consts::FRAC_2_PI * (bt * ct * at).atan()),
    );
    let t0 = dt * weight(bt, ct, et, at) * cos_ap;
    let br = al.qbz9 * s.lky / s.lmuy + al.qbz10 * ly.by * ly.cy;
    let dr = q.fz
        * t.r0
        * ((al.qdz6 + al.qdz7 * dfz) * s.lres
            + ((al.qdz8 + al.qdz9 * dfz) * (1.0 + al.ppz2 * dpi)
                + (al.qdz10 + al.qdz11 * dfz) * g.abs())
                * g
                * s.lkzc)
        * s.lmuy
        * sgn_vx
        * q.alpha.cos();
    let mzr0 = dr * (br * ar).atan().cos() * cos_ap;
    let mz0 = -t0 * ly0.fy0 + mzr0;

    // Combined longitudinal force (4.E50–4.E57).
    let exa = clamp_curvature(lo.rex1 + lo.rex2 * dfz);
    let bxa = (lo.rbx1 + lo.rbx3 * g * g) * (lo.rbx2 * q.kappa).atan().cos() * s.lxal;
    let gxa = weight(bxa, lo.rcx1, exa, q.alpha + lo.rhx1) / weight(bxa, lo.rcx1, exa, lo.rhx1);
    let fx = gxa * fx0;

    // Combined lateral force (4.E58–4.E67).
    let c = t.lat;
    let dvyk =
        ly.muy * q.fz * (c.rvy1 + c.rvy2 * dfz + c.rvy3 * g) * (c.rvy4 * q.alpha).atan().cos();
    let svyk = dvyk * (c.rvy5 * (c.rvy6 * q.kappa).atan()).sin() * s.lvyka;
    let shyk = c.rhy1 + c.rhy2 * dfz;
    let eyk = clamp_curvature(c.rey1 + c.rey2 * dfz);
    let byk = (c.rby1 + c.rby4 * g * g) * (c.rby2 * (q.alpha - c.rby3)).atan().cos() * s.lyka;
    let gyk = weight(byk, c.rcy1, eyk, q.kappa + shyk) / weight(byk, c.rcy1, eyk, shyk);
    let fy = gyk * fy0 + svyk;

    // Combined aligning moment (4.E71–4.E78; equivalent slips and s as
    // Besselink 2010).
    let ratio = kxk / kya_eps * q.kappa;
    let at_eq = (at.tan() * at.tan() + ratio * ratio).sqrt().atan() * sgn(at);
    let ar_eq = (ar.tan() * ar.tan() + ratio * ratio).sqrt().atan() * sgn(ar);
    let fy_trail = gyk * ly0.fy0;
    let trail = dt * weight(bt, ct, et, at_eq) * cos_ap * s.lfzo;
    let mzr = dr * (br * ar_eq).atan().cos();
    let arm = t.r0 * (al.ssz1 + al.ssz2 * (fy / t.fnomin) + (al.ssz3 + al.ssz4 * dfz) * g) * s.ls;
    let mz = -trail * fy_trail + mzr + arm * fx;
    Forces {
        fx,
        fy,
        mz,
        fx0,
        fy0,
        mz0,
    }
}

/// The derivatives of the reference table (and of `handling tyre`), by
/// forward mode: of the combined `Fy` with respect to α, `Fz` and the
/// lateral coefficients PKY1, PDY1, PCY1, PEY1, and of the combined `Fx`
/// with respect to κ.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Derivatives {
    pub dfy_dalpha: f64,
    pub dfy_dfz: f64,
    pub dfx_dkappa: f64,
    pub dfy_dpky1: f64,
    pub dfy_dpdy1: f64,
    pub dfy_dpcy1: f64,
    pub dfy_dpey1: f64,
}

/// [`Derivatives`] at the point `q`.
///
/// ```
/// use adrift_vehicle::mf61::{derivatives, forces, Point};
/// use adrift_vehicle::tir;
///
/// let t = tir::parse(include_str!("../tests/fixtures/mf61/MagicFormula61_Parameters.tir"), "e.tir").unwrap().mf61;
/// let q = Point { fz: 6752.0, kappa: 0.0, alpha: 0.0, gamma: 0.0, vx: 16.7, p: 260000.0 };
/// let d = derivatives(&t, &q);
/// // At zero slip dFy/dα is the cornering stiffness Kyα (the file's −137 kN/rad), to the shifts:
/// assert!((d.dfy_dalpha / -137436.333 - 1.0).abs() < 0.01);
/// ```
pub fn derivatives(t: &Mf61, q: &Point) -> Derivatives {
    let along_point = |f: fn(&mut Point)| {
        let mut dq = Point::zero();
        f(&mut dq);
        forces_jvp(t, q, &Mf61::zero(), &dq).1
    };
    let along_tyre = |f: fn(&mut Mf61)| {
        let mut dt = Mf61::zero();
        f(&mut dt);
        forces_jvp(t, q, &dt, &Point::zero()).1
    };
    Derivatives {
        dfy_dalpha: along_point(|q| q.alpha = 1.0).fy,
        dfy_dfz: along_point(|q| q.fz = 1.0).fy,
        dfx_dkappa: along_point(|q| q.kappa = 1.0).fx,
        dfy_dpky1: along_tyre(|t| t.lat.pky1 = 1.0).fy,
        dfy_dpdy1: along_tyre(|t| t.lat.pdy1 = 1.0).fy,
        dfy_dpcy1: along_tyre(|t| t.lat.pcy1 = 1.0).fy,
        dfy_dpey1: along_tyre(|t| t.lat.pey1 = 1.0).fy,
    }
}
