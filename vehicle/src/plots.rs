//! The study's figures as SVG (plotters, no font backend: text is laid out
//! with plotters' built-in metrics and rendered by the SVG viewer) and its
//! step-steer time series as CSV.

use crate::GRAVITY;
use crate::error::Error;
use crate::manoeuvre::lateral_accel;
use crate::output::Staging;
use crate::study::Study;
use crate::tyre::pacejka;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

type Res = Result<(), Box<dyn std::error::Error>>;

const W: (u32, u32) = (800, 520);
const COLOURS: [RGBColor; 4] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
];

/// The files [`write_all`] writes, in order.
pub const FILES: [&str; 12] = [
    "pacejka.svg",
    "step_steer.svg",
    "rear_scale_sweep.svg",
    "oversteer.svg",
    "sensitivity.svg",
    "yaw_gain_vs_speed.svg",
    "iso4138_steer.svg",
    "iso7401_gain.svg",
    "iso7401_phase.svg",
    "fmvss126_ratios.svg",
    "step_steer.csv",
    "index.html",
];

/// Writes every figure, the CSV and `index.html` — the report text
/// `report`, a table of its headline figures and every plot inline, one
/// self-contained page readable offline — into `dir` (created if missing)
/// and returns their paths. Every file is drawn in memory and written to a
/// temporary file beside its final name first; only when all are written
/// are they renamed into place, so a run that fails leaves the report as
/// it was, concurrent runs into one directory leave whole files (each
/// from one run), and a link planted at a report name is replaced, never
/// followed.
///
/// ```no_run
/// use adrift_vehicle::{manoeuvre::Settings, plots, single_track::Vehicle, study::Study};
/// let s = Study::run(&Vehicle::sedan(), &Settings::default()).unwrap();
/// let dir = std::path::Path::new("handling-report");
/// let files = plots::write_all(&s, &s.report("the built-in sedan"), dir).unwrap();
/// assert_eq!(files.len(), plots::FILES.len());
/// ```
pub fn stage_all(
    study: &Study,
    report: &str,
    dir: &Path,
    out: &mut Outputs,
) -> Result<Vec<PathBuf>, Error> {
    type Draw = fn(&Study, &mut String) -> Res;
    let draws: [Draw; 11] = [
        pacejka_curves,
        step_response,
        rear_scale_sweep,
        oversteer,
        sensitivity,
        gain_vs_speed,
        study_circular,
        study_gain,
        study_phase,
        study_dwell,
        csv,
    ];
    let mut texts = Vec::with_capacity(FILES.len());
    for (name, draw) in FILES.iter().zip(draws) {
        let mut text = String::new();
        draw(study, &mut text).map_err(|e| Error::Io {
            path: dir.join(name),
            reason: e.to_string(),
        })?;
        texts.push(text);
    }
    let page = index_html(study, report, &FILES, &texts);
    texts.push(page);
    stage_files(
        dir,
        (FILES.iter().zip(texts))
            .map(|(name, text)| {
                let f: Drawing = Box::new(move |o| {
                    o.push_str(&text);
                    Ok(())
                });
                (*name, f)
            })
            .collect(),
        out,
    )
}

/// [`stage_all`] and commit: whole files or none.
pub fn write_all(study: &Study, report: &str, dir: &Path) -> Result<Vec<PathBuf>, Error> {
    let mut out = Outputs::default();
    stage_all(study, report, dir, &mut out)?;
    out.commit()
}

/// `<`, `>`, `&` and quotes as HTML entities.
fn escape(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '&' => out.push_str("&amp;"),
            '"' => out.push_str("&quot;"),
            c => out.push(c),
        }
    }
    out
}

/// The report page: the headline figures as a table, the report text, and
/// each SVG inline (no script, no link outside the page).
fn index_html(study: &Study, report: &str, names: &[&str], texts: &[String]) -> String {
    use std::fmt::Write as _;
    let lin = &study.linear;
    let st = &study.standard;
    let mut rows: Vec<(String, String)> = vec![
        (
            "linear understeer gradient K_us".into(),
            format!("{:.5} rad/(m/s²)", lin.understeer_gradient),
        ),
        (
            "steady yaw-rate gain r/δ (linear)".into(),
            format!("{:.3} 1/s", lin.yaw_rate_gain),
        ),
        (
            format!(
                "step steer {:.1}°: yaw rate at {} s",
                study.step.params.steer.to_degrees(),
                study.step.t_end
            ),
            format!("{:.2} deg/s", study.step.yaw_rate.to_degrees()),
        ),
        (
            "1° gate: nonlinear vs linear".into(),
            format!(
                "{:.2} % ({})",
                100.0 * study.gate.error,
                if study.gate.pass { "PASS" } else { "FAIL" }
            ),
        ),
    ];
    if let Some(c) = &st.circular {
        rows.push((
            "ISO 4138 K_us at 4 m/s²".into(),
            format!("{:.5} rad/(m/s²)", c.understeer_gradient),
        ));
    }
    if let Some(t) = &st.transfer {
        rows.push((
            "ISO 7401 yaw phase at 1 Hz".into(),
            format!("{:.2}°", t.at_1hz.yaw_rate.phase.to_degrees()),
        ));
        rows.push((
            "ISO 7401 resonance, peak ratio".into(),
            match &t.resonance {
                Some(r) => format!("{:.3} Hz, {:.3}", r.frequency, t.peak_ratio),
                None => "none to 5 Hz, 1".into(),
            },
        ));
    }
    if let Some((_, _, m, _)) = st.dwell.as_ref().and_then(|d| d.worst()) {
        let d = st.dwell.as_ref().map_or(0, |d| d.runs.len());
        let passes = st
            .dwell
            .as_ref()
            .map_or(0, |d| d.runs.iter().filter(|r| r.passes()).count());
        rows.push((
            "FMVSS 126: runs passing, worst margin".into(),
            format!("{passes} of {d}, {m:+.3}"),
        ));
    }
    let mut o = String::new();
    let _ = write!(
        o,
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n\
         <title>adrift handling study</title>\n<style>\n\
         body {{ font-family: sans-serif; max-width: 1100px; margin: 2em auto; padding: 0 1em; color: #222; }}\n\
         table {{ border-collapse: collapse; margin: 1em 0; }}\n\
         td, th {{ border: 1px solid #bbb; padding: 0.3em 0.7em; text-align: left; }}\n\
         pre {{ background: #f6f6f6; padding: 1em; overflow-x: auto; font-size: 0.85em; }}\n\
         figure {{ margin: 1.5em 0; }} figcaption {{ color: #555; }}\n\
         figure svg {{ max-width: 100%; height: auto; }}\n\
         </style>\n</head>\n<body>\n<h1>adrift handling study</h1>\n"
    );
    o.push_str("<h2>Headline figures</h2>\n<table>\n<tr><th>figure</th><th>value</th></tr>\n");
    for (k, v) in rows {
        let _ = writeln!(o, "<tr><td>{}</td><td>{}</td></tr>", escape(&k), escape(&v));
    }
    o.push_str("</table>\n<h2>Report</h2>\n<pre>");
    o.push_str(&escape(report));
    o.push_str("</pre>\n<h2>Plots</h2>\n");
    for (name, text) in names.iter().zip(texts) {
        if let Some(svg) = name.strip_suffix(".svg").map(|_| text) {
            // The SVG's own XML declaration is not valid inside HTML.
            let body = svg.find("<svg").map_or(svg.as_str(), |i| &svg[i..]);
            let _ = writeln!(
                o,
                "<figure>\n{body}\n<figcaption>{name}</figcaption>\n</figure>"
            );
        }
    }
    o.push_str("<p>The step steer's time series: <a href=\"step_steer.csv\">step_steer.csv</a>.</p>\n</body>\n</html>\n");
    o
}

fn range(values: impl Iterator<Item = f64>, pad: f64) -> std::ops::Range<f64> {
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
        (a.min(v), b.max(v))
    });
    if !(lo.is_finite() && hi.is_finite()) {
        return 0.0..1.0;
    }
    let span = (hi - lo).max(1e-12);
    (lo - pad * span)..(hi + pad * span)
}

fn pacejka_curves(s: &Study, out: &mut String) -> Res {
    let car = &s.vehicle;
    let (fzf, fzr) = (car.front_axle_load(), car.rear_axle_load());
    let alphas: Vec<f64> = (0..=400).map(|k| -0.3 + 0.6 * k as f64 / 400.0).collect();
    let front: Vec<(f64, f64)> = alphas
        .iter()
        .map(|&a| (a.to_degrees(), pacejka(a, fzf, &car.front_tyre)))
        .collect();
    let rear: Vec<(f64, f64)> = alphas
        .iter()
        .map(|&a| {
            (
                a.to_degrees(),
                car.rear_scale * pacejka(a, fzr, &car.rear_tyre),
            )
        })
        .collect();
    let cf = s.linear.front_stiffness;
    let fmax = 1.3 * fzf.max(fzr) * car.front_tyre.mu.max(car.rear_tyre.mu);
    let linear: Vec<(f64, f64)> = alphas
        .iter()
        .map(|&a| (a.to_degrees(), -cf * a))
        .filter(|p| p.1.abs() <= fmax)
        .collect();
    let root = SVGBackend::with_string(out, W).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "Pacejka tyre: linear near zero, saturating at the grip limit",
            ("sans-serif", 20),
        )
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(-17.5..17.5, -fmax..fmax)?;
    chart
        .configure_mesh()
        .x_desc("slip angle α (deg)")
        .y_desc("lateral force Fy (N)")
        .draw()?;
    for (pts, label, c) in [
        (front, "front tyre", COLOURS[0]),
        (rear, "rear tyre", COLOURS[1]),
    ] {
        chart
            .draw_series(LineSeries::new(pts, c.stroke_width(2)))?
            .label(label)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
    }
    chart
        .draw_series(DashedLineSeries::new(linear, 6, 4, BLACK.stroke_width(1)))?
        .label("linear (−C_f α)")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK));
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK)
        .draw()?;
    root.present()?;
    Ok(())
}

/// One panel of the step-steer figure: title, unit, (t, value) points.
type Panel<'a> = (&'a str, &'a str, Vec<(f64, f64)>);

fn step_response(s: &Study, out: &mut String) -> Res {
    let r = &s.step;
    let u = r.params.car.speed;
    let series: [Panel; 3] = [
        (
            "Yaw rate r",
            "deg/s",
            r.times
                .iter()
                .zip(&r.states)
                .map(|(t, x)| (*t, x[1].to_degrees()))
                .collect(),
        ),
        (
            "Sideslip β",
            "deg",
            r.times
                .iter()
                .zip(&r.states)
                .map(|(t, x)| (*t, x[0].atan2(u).to_degrees()))
                .collect(),
        ),
        (
            "Lateral acceleration",
            "g",
            r.times
                .iter()
                .zip(&r.states)
                .map(|(t, x)| (*t, lateral_accel(&r.params, *x) / GRAVITY))
                .collect(),
        ),
    ];
    let root = SVGBackend::with_string(out, (1400, 460)).into_drawing_area();
    root.fill(&WHITE)?;
    let root = root.titled(
        &format!(
            "Step steer ({:.0}°) at {} m/s",
            r.params.steer.to_degrees(),
            u
        ),
        ("sans-serif", 22),
    )?;
    let panels = root.split_evenly((1, 3));
    for (area, (title, unit, pts)) in panels.iter().zip(series) {
        let y = range(pts.iter().map(|p| p.1).chain([0.0]), 0.08);
        let mut chart = ChartBuilder::on(area)
            .caption(title, ("sans-serif", 18))
            .margin(10)
            .x_label_area_size(36)
            .y_label_area_size(56)
            .build_cartesian_2d(0.0..r.t_end, y)?;
        chart
            .configure_mesh()
            .x_desc("time (s)")
            .y_desc(unit)
            .draw()?;
        chart.draw_series(LineSeries::new(pts, COLOURS[0].stroke_width(2)))?;
    }
    root.present()?;
    Ok(())
}

fn rear_scale_sweep(s: &Study, out: &mut String) -> Res {
    let pts: Vec<(f64, f64)> = s.rear_scale_sweep.iter().map(|p| (p.x, p.gain)).collect();
    let k0 = s.vehicle.rear_scale;
    let g0 = s.gate.yaw_rate / s.gate.steer;
    let slope = s.gradient.reverse / s.gate.steer;
    let xs = range(pts.iter().map(|p| p.0), 0.05);
    let ys = range(pts.iter().map(|p| p.1), 0.25);
    // Many points, kept inside the axes: plotters clips a dashed segment
    // that leaves them by dropping it, not by cutting it.
    let tangent: Vec<(f64, f64)> = (0..=200)
        .map(|i| xs.start + (xs.end - xs.start) * i as f64 / 200.0)
        .map(|k| (k, g0 + slope * (k - k0)))
        .filter(|p| ys.contains(&p.1))
        .collect();
    let root = SVGBackend::with_string(out, W).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "Stiffer rear -> more understeer -> lower yaw-rate gain",
            ("sans-serif", 20),
        )
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(xs, ys)?;
    chart
        .configure_mesh()
        .x_desc("rear stiffness scale k_r")
        .y_desc("yaw-rate gain r/δ (1/s)")
        .draw()?;
    chart
        .draw_series(LineSeries::new(pts.clone(), COLOURS[0].stroke_width(2)))?
        .label("yaw-rate gain at 4 s (1°)")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], COLOURS[0].stroke_width(2)));
    chart.draw_series(pts.iter().map(|p| Circle::new(*p, 4, COLOURS[0].filled())))?;
    chart
        .draw_series(DashedLineSeries::new(
            tangent,
            8,
            5,
            COLOURS[3].stroke_width(2),
        ))?
        .label(format!("AD tangent at k_r = {k0}"))
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], COLOURS[3].stroke_width(2)));
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK)
        .draw()?;
    root.present()?;
    Ok(())
}

fn oversteer(s: &Study, out: &mut String) -> Res {
    let root = SVGBackend::with_string(out, W).into_drawing_area();
    root.fill(&WHITE)?;
    let ys = range(
        s.oversteer
            .iter()
            .flat_map(|c| c.trace.iter().map(|p| p.1.to_degrees())),
        0.05,
    );
    let t_end = s
        .oversteer
        .iter()
        .filter_map(|c| c.trace.last().map(|p| p.0))
        .fold(1.0, f64::max);
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "Too soft a rear: the yaw rate diverges (2° step steer)",
            ("sans-serif", 20),
        )
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..t_end, ys)?;
    chart
        .configure_mesh()
        .x_desc("time (s)")
        .y_desc("yaw rate (deg/s)")
        .draw()?;
    for (i, case) in s.oversteer.iter().enumerate() {
        let c = COLOURS[i % COLOURS.len()];
        chart
            .draw_series(LineSeries::new(
                case.trace.iter().map(|p| (p.0, p.1.to_degrees())),
                c.stroke_width(2),
            ))?
            .label(format!(
                "k_r = {:.2}, K_us = {:+.5}",
                case.rear_scale, case.understeer_gradient
            ))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK)
        .draw()?;
    root.present()?;
    Ok(())
}

fn sensitivity(s: &Study, out: &mut String) -> Res {
    let n = s.sensitivity.len();
    let root = SVGBackend::with_string(out, (800, 40 + 32 * n as u32 + 80)).into_drawing_area();
    root.fill(&WHITE)?;
    let xs = range(s.sensitivity.iter().map(|e| e.elasticity).chain([0.0]), 0.1);
    let names: Vec<String> = s.sensitivity.iter().map(|e| e.name.clone()).collect();
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "Sensitivity of the yaw-rate gain: elasticity ∂ln(r/δ)/∂ln p",
            ("sans-serif", 20),
        )
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(130)
        .build_cartesian_2d(xs, -0.5..(n as f64 - 0.5))?;
    chart
        .configure_mesh()
        .disable_y_mesh()
        .y_labels(n)
        .y_label_formatter(&|y| {
            let i = y.round();
            if (y - i).abs() < 1e-6 && i >= 0.0 && (i as usize) < names.len() {
                names[names.len() - 1 - i as usize].clone()
            } else {
                String::new()
            }
        })
        .x_desc("% change of the gain per % of the parameter")
        .draw()?;
    chart.draw_series(s.sensitivity.iter().enumerate().map(|(i, e)| {
        let y = (n - 1 - i) as f64;
        let c = if e.elasticity >= 0.0 {
            COLOURS[0]
        } else {
            COLOURS[3]
        };
        Rectangle::new([(0.0, y - 0.35), (e.elasticity, y + 0.35)], c.filled())
    }))?;
    root.present()?;
    Ok(())
}

fn gain_vs_speed(s: &Study, out: &mut String) -> Res {
    let nl: Vec<(f64, f64)> = s.speed_sweep.iter().map(|p| (p.x, p.gain)).collect();
    let lin: Vec<(f64, f64)> = s.speed_sweep.iter().map(|p| (p.x, p.linear_gain)).collect();
    let xs = range(nl.iter().map(|p| p.0), 0.02);
    let ys = range(nl.iter().chain(&lin).map(|p| p.1).chain([0.0]), 0.08);
    let root = SVGBackend::with_string(out, W).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "Steady yaw-rate gain over speed (0.5° steer)",
            ("sans-serif", 20),
        )
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(xs, ys)?;
    chart
        .configure_mesh()
        .x_desc("speed U (m/s)")
        .y_desc("yaw-rate gain r/δ (1/s)")
        .draw()?;
    chart
        .draw_series(LineSeries::new(nl.clone(), COLOURS[0].stroke_width(2)))?
        .label("nonlinear steady state (Newton)")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], COLOURS[0].stroke_width(2)));
    chart.draw_series(nl.iter().map(|p| Circle::new(*p, 3, COLOURS[0].filled())))?;
    chart
        .draw_series(DashedLineSeries::new(lin, 6, 4, BLACK.stroke_width(1)))?
        .label("linear theory U/(L + K_us U²)")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK));
    if let Some(u) = s.linear.characteristic_speed {
        chart.draw_series(DashedLineSeries::new(
            [(u, 0.0), (u, s.linear.yaw_rate_gain.max(0.0) * 2.0)],
            4,
            4,
            COLOURS[2].stroke_width(1),
        ))?;
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerRight)
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK)
        .draw()?;
    root.present()?;
    Ok(())
}

fn csv(s: &Study, out: &mut String) -> Res {
    let r = &s.step;
    let u = r.params.car.speed;
    out.push_str(
        "time_s,lateral_velocity_m_s,yaw_rate_rad_s,yaw_rate_deg_s,sideslip_deg,lateral_accel_g\n",
    );
    for (t, x) in r.times.iter().zip(&r.states) {
        out.push_str(&format!(
            "{t},{},{},{},{},{}\n",
            x[0],
            x[1],
            x[1].to_degrees(),
            x[0].atan2(u).to_degrees(),
            lateral_accel(&r.params, *x) / GRAVITY
        ));
    }
    Ok(())
}

/// The files [`write_tyre`] writes, in order.
pub const TYRE_FILES: [&str; 3] = [
    "tyre_fy_alpha.svg",
    "tyre_fx_kappa.svg",
    "tyre_friction_ellipse.svg",
];

/// An MF 6.1 tyre's curves at the point `q`'s inclination, speed and
/// pressure: `Fy–α` (pure slip) at 0.5, 1 and 1.5 × FNOMIN, `Fx–κ` at the
/// same loads, and the friction ellipse (combined `Fy` against `Fx` as κ
/// sweeps, at several slip angles) at `q`'s load — over the file's ranges
/// where it gives them. Written as [`write_all`] writes (whole files or none).
pub fn stage_tyre(
    tir: &crate::tir::TirFile,
    q: &crate::mf61::Point,
    dir: &Path,
    out: &mut Outputs,
) -> Result<Vec<PathBuf>, Error> {
    type Draw = fn(&crate::tir::TirFile, &crate::mf61::Point, &mut String) -> Res;
    let draws: [Draw; 3] = [tyre_fy_alpha, tyre_fx_kappa, tyre_ellipse];
    stage_files(
        dir,
        (TYRE_FILES.iter().zip(draws))
            .map(|(name, draw)| {
                let f: Drawing = Box::new(move |o| draw(tir, q, o));
                (*name, f)
            })
            .collect(),
        out,
    )
}

/// [`stage_tyre`] and commit: whole files or none.
pub fn write_tyre(
    tir: &crate::tir::TirFile,
    q: &crate::mf61::Point,
    dir: &Path,
) -> Result<Vec<PathBuf>, Error> {
    let mut out = Outputs::default();
    stage_tyre(tir, q, dir, &mut out)?;
    out.commit()
}

/// `n + 1` points from `lo` to `hi`.
fn span(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    (0..=n)
        .map(|i| lo + (hi - lo) * i as f64 / n as f64)
        .collect()
}

/// Curves `(label, points)` on one chart.
fn tyre_chart(
    out: &mut String,
    title: &str,
    x: &str,
    y: &str,
    curves: Vec<(String, Vec<(f64, f64)>)>,
) -> Res {
    chart(out, title, x, y, curves, Vec::new())
}

/// Curves `(label, points)` and marked points `(label, points)` (circles,
/// in the colours of the curves in order) on one chart.
fn chart(
    out: &mut String,
    title: &str,
    x: &str,
    y: &str,
    curves: Vec<(String, Vec<(f64, f64)>)>,
    marks: Vec<(String, Vec<(f64, f64)>)>,
) -> Res {
    let pts = curves.iter().chain(&marks).flat_map(|c| c.1.iter());
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for &(a, b) in pts {
        (x0, x1, y0, y1) = (x0.min(a), x1.max(a), y0.min(b), y1.max(b));
    }
    if x0 > x1 {
        // Nothing to draw (a test that could not run): an empty frame.
        (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
    }
    if x0.is_nan() || x0 >= x1 {
        (x0, x1) = (x0 - 1.0, x0 + 1.0);
    }
    let pad = 0.05 * (y1 - y0).abs().max(1e-9);
    let root = SVGBackend::with_string(out, W).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(x0..x1, (y0 - pad)..(y1 + pad))?;
    chart.configure_mesh().x_desc(x).y_desc(y).draw()?;
    for (i, (label, p)) in curves.into_iter().enumerate() {
        let c = COLOURS[i % COLOURS.len()];
        chart
            .draw_series(LineSeries::new(p, c.stroke_width(2)))?
            .label(label)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
    }
    for (i, (label, p)) in marks.into_iter().enumerate() {
        let c = COLOURS[i % COLOURS.len()];
        chart
            .draw_series(p.into_iter().map(|q| Circle::new(q, 4, c.stroke_width(2))))?
            .label(label)
            .legend(move |(x, y)| Circle::new((x + 10, y), 4, c.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK)
        .draw()?;
    root.present()?;
    Ok(())
}

/// One file's drawing, into the string it is given.
type Drawing<'a> = Box<dyn Fn(&mut String) -> Res + 'a>;

/// Every output of one command, staged: files are written to temporaries
/// beside their targets ([`Staging`]) and directories created as needed,
/// and only [`Outputs::commit`] renames the files into place. Dropped
/// uncommitted (a later step failed), it removes its temporaries and the
/// directories it created, so a run that fails writes nothing.
///
/// ```
/// use adrift_vehicle::plots::Outputs;
/// let dir = std::env::temp_dir().join(format!("adrift-doc-outputs-{}", std::process::id()));
/// let _ = std::fs::remove_dir_all(&dir);
/// let mut o = Outputs::default();
/// o.dir(&dir.join("plots")).unwrap();
/// o.file(&dir.join("plots").join("a.txt"), b"a").unwrap();
/// drop(o); // not committed: nothing is left, not even the directories
/// assert!(!dir.exists());
/// let mut o = Outputs::default();
/// o.dir(&dir).unwrap();
/// o.file(&dir.join("b.txt"), b"b").unwrap();
/// assert_eq!(o.commit().unwrap(), vec![dir.join("b.txt")]);
/// assert_eq!(std::fs::read(dir.join("b.txt")).unwrap(), b"b");
/// ```
#[derive(Debug, Default)]
pub struct Outputs {
    staged: Option<Staging>,
    /// Directories this set created, outermost first.
    made: Vec<PathBuf>,
}

impl Outputs {
    /// Makes `dir` a directory (creating it and any missing parents, each
    /// removed again if the set is not committed). A dangling symbolic link
    /// or anything else in the way is refused by name.
    pub fn dir(&mut self, dir: &Path) -> Result<(), Error> {
        let io = |path: &Path, reason: String| Error::Io {
            path: path.to_path_buf(),
            reason,
        };
        let mut missing = Vec::new();
        let mut at = Some(dir);
        while let Some(d) = at.filter(|d| !d.as_os_str().is_empty()) {
            match std::fs::symlink_metadata(d) {
                Ok(m) if m.is_dir() => break,
                Ok(m) if m.file_type().is_symlink() => {
                    if std::fs::metadata(d).is_ok_and(|m| m.is_dir()) {
                        break;
                    }
                    let to = std::fs::read_link(d)
                        .map(|t| {
                            format!(" (to `{}`)", crate::error::clip(&t.display().to_string()))
                        })
                        .unwrap_or_default();
                    let what = if std::fs::metadata(d).is_ok() {
                        "is a symbolic link to something that is not a directory"
                    } else {
                        "is a dangling symbolic link"
                    };
                    return Err(io(d, format!("{what}{to}; nothing was written")));
                }
                Ok(_) => {
                    return Err(io(d, "not a directory; nothing was written".into()));
                }
                Err(_) => missing.push(d.to_path_buf()),
            }
            at = d.parent();
        }
        for d in missing.into_iter().rev() {
            match std::fs::create_dir(&d) {
                Ok(()) => self.made.push(d),
                // Made meanwhile by another run: it is not ours to remove.
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists && d.is_dir() => {}
                Err(e) => return Err(io(&d, e.to_string())),
            }
        }
        Ok(())
    }

    /// Stages `bytes` for `path`, whose directory must exist (or have been
    /// made by [`Outputs::dir`]); a link at `path` is replaced, not followed.
    pub fn file(&mut self, path: &Path, bytes: &[u8]) -> Result<(), Error> {
        self.staged
            .get_or_insert_with(Staging::default)
            .add(path, bytes)
    }

    /// Renames every staged file into place; returns their paths.
    pub fn commit(mut self) -> Result<Vec<PathBuf>, Error> {
        let files = match self.staged.take() {
            Some(s) => s.commit()?,
            None => Vec::new(),
        };
        self.made.clear();
        Ok(files)
    }
}

impl Drop for Outputs {
    fn drop(&mut self) {
        // The temporaries first, then the (now empty) directories made.
        drop(self.staged.take());
        for d in self.made.iter().rev() {
            let _ = std::fs::remove_dir(d);
        }
    }
}

/// Draws each `(name, draw)` and stages it in `dir` (see [`Outputs`]);
/// returns the paths staged.
fn stage_files(
    dir: &Path,
    draws: Vec<(&str, Drawing<'_>)>,
    out: &mut Outputs,
) -> Result<Vec<PathBuf>, Error> {
    out.dir(dir)?;
    let mut paths = Vec::new();
    for (name, draw) in draws {
        let path = dir.join(name);
        let mut text = String::new();
        draw(&mut text).map_err(|e| Error::Io {
            path: path.clone(),
            reason: e.to_string(),
        })?;
        out.file(&path, text.as_bytes())?;
        paths.push(path);
    }
    Ok(paths)
}

/// The files [`write_circular`] writes.
pub const CIRCULAR_FILES: [&str; 2] = ["iso4138_steer.svg", "iso4138_sideslip.svg"];

type SteadyCircle<P = crate::single_track::Vehicle> = crate::circular::CircularPoint<P>;

/// `at`'s steady states on 60 points up to the largest `|a_y|` of
/// `points`, in their turn's direction, ending early where the car has no
/// steady state.
fn circle_curve<P>(
    at: &dyn Fn(f64) -> Result<SteadyCircle<P>, Error>,
    points: &[SteadyCircle<P>],
) -> Vec<SteadyCircle<P>> {
    let top = points
        .iter()
        .map(|p| p.lateral_accel.abs())
        .fold(0.0, f64::max);
    let sign = if points.iter().all(|p| p.lateral_accel < 0.0) {
        -1.0
    } else {
        1.0
    };
    span(top / 60.0, top, 59)
        .into_iter()
        .map_while(|ay| at(sign * ay).ok())
        .collect()
}

fn pick_circle<P>(set: &[SteadyCircle<P>], f: &dyn Fn(&SteadyCircle<P>) -> f64) -> Vec<(f64, f64)> {
    set.iter().map(|p| (p.lateral_accel, f(p))).collect()
}

/// ISO 4138's steer against `a_y`, with the neutral car's Ackermann steer
/// `L a_y / U²` at constant speed (`L/R` at constant radius) beside it.
fn circle_steer_chart<P>(
    out: &mut String,
    curve: &[SteadyCircle<P>],
    points: &[SteadyCircle<P>],
    method: &str,
    ackermann: &dyn Fn(&SteadyCircle<P>) -> f64,
) -> Res {
    chart(
        out,
        &format!("ISO 4138 steady-state circle ({method}): steer"),
        "lateral acceleration (m/s²)",
        "road-wheel steer (deg)",
        vec![
            (
                "steer".into(),
                pick_circle(curve, &|p| p.steer.to_degrees()),
            ),
            (
                "neutral steer (Ackermann)".into(),
                pick_circle(curve, &|p| ackermann(p).to_degrees()),
            ),
        ],
        vec![(
            "asked".into(),
            pick_circle(points, &|p| p.steer.to_degrees()),
        )],
    )
}

/// ISO 4138's curves: the road-wheel steer and the sideslip against the
/// lateral acceleration from `at` (one method's steady state), with `points`
/// marked and the neutral car's steer for a `wheelbase` (m) beside it;
/// written as [`write_all`] writes (whole files or none).
pub fn stage_circular<P>(
    at: &dyn Fn(f64) -> Result<SteadyCircle<P>, Error>,
    points: &[SteadyCircle<P>],
    radius: Option<f64>,
    wheelbase: f64,
    dir: &Path,
    out: &mut Outputs,
) -> Result<Vec<PathBuf>, Error> {
    let curve = circle_curve(at, points);
    let method = match radius {
        Some(r) => format!("constant radius {} m", crate::error::num(r)),
        None => "constant speed".into(),
    };
    let neutral = move |p: &SteadyCircle<P>| match radius {
        Some(r) => wheelbase / r,
        None => wheelbase * p.lateral_accel / (p.speed * p.speed),
    };
    let steer = |out: &mut String| circle_steer_chart(out, &curve, points, &method, &neutral);
    let sideslip = |out: &mut String| {
        chart(
            out,
            &format!("ISO 4138 steady-state circle ({method}): sideslip"),
            "lateral acceleration (m/s²)",
            "sideslip angle (deg)",
            vec![(
                "sideslip".into(),
                pick_circle(&curve, &|p| p.sideslip().to_degrees()),
            )],
            vec![(
                "asked".into(),
                pick_circle(points, &|p| p.sideslip().to_degrees()),
            )],
        )
    };
    stage_files(
        dir,
        vec![
            (CIRCULAR_FILES[0], Box::new(steer)),
            (CIRCULAR_FILES[1], Box::new(sideslip)),
        ],
        out,
    )
}

/// [`stage_circular`] and commit: whole files or none.
pub fn write_circular<P>(
    at: &dyn Fn(f64) -> Result<SteadyCircle<P>, Error>,
    points: &[SteadyCircle<P>],
    radius: Option<f64>,
    wheelbase: f64,
    dir: &Path,
) -> Result<Vec<PathBuf>, Error> {
    let mut out = Outputs::default();
    stage_circular(at, points, radius, wheelbase, dir, &mut out)?;
    out.commit()
}

/// Measured against fitted, one chart per channel (`fit_<channel>.svg`),
/// written as [`write_all`] writes.
pub fn stage_fit(
    m: &crate::identify::Measurement,
    fitted: &[Vec<f64>],
    dir: &Path,
    out: &mut Outputs,
) -> Result<Vec<PathBuf>, Error> {
    let names: Vec<String> = m
        .channels
        .iter()
        .map(|c| format!("fit_{}.svg", c.0))
        .collect();
    let t = &m.trace.times;
    let mut draws: Vec<(&str, Drawing<'_>)> = Vec::new();
    for (((channel, data), fit), name) in m.channels.iter().zip(fitted).zip(&names) {
        let draw: Drawing<'_> = Box::new(move |out: &mut String| {
            chart(
                out,
                &format!("measured and fitted: {channel}"),
                "time (s)",
                channel,
                vec![(
                    "fitted".into(),
                    t.iter().copied().zip(fit.iter().copied()).collect(),
                )],
                vec![(
                    "measured".into(),
                    t.iter().copied().zip(data.iter().copied()).collect(),
                )],
            )
        });
        draws.push((name.as_str(), draw));
    }
    stage_files(dir, draws, out)
}

/// [`stage_fit`] and commit: whole files or none.
pub fn write_fit(
    m: &crate::identify::Measurement,
    fitted: &[Vec<f64>],
    dir: &Path,
) -> Result<Vec<PathBuf>, Error> {
    let mut out = Outputs::default();
    stage_fit(m, fitted, dir, &mut out)?;
    out.commit()
}

/// The files [`write_frequency`] writes.
pub const FREQUENCY_FILES: [&str; 2] = ["iso7401_gain.svg", "iso7401_phase.svg"];

type Freq<P = crate::single_track::Vehicle> = crate::transfer::Point<P>;

fn pick_freq<P>(set: &[Freq<P>], f: &dyn Fn(&Freq<P>) -> f64) -> Vec<(f64, f64)> {
    set.iter().map(|p| (p.frequency, f(p))).collect()
}

/// The linearisation's curve to `top` Hz and its steady point.
type Linearised<M, const N: usize> = crate::transfer::LinearisedModel<M, N>;

/// A frequency curve and its steady (0 Hz) point.
type Curve<P> = (Vec<Freq<P>>, Freq<P>);

fn frequency_curve<M: crate::car::Model<N>, const N: usize>(
    lin: &Linearised<M, N>,
    top: f64,
) -> Result<Curve<M::P>, Error> {
    let curve = span(0.0, top, 400)
        .into_iter()
        .map(|f| lin.at(f))
        .collect::<Result<_, _>>()?;
    Ok((curve, lin.at(0.0)?))
}

/// ISO 7401's gains over their steady values (`phase` false) or phases.
fn frequency_chart<P>(
    out: &mut String,
    curve: &[Freq<P>],
    steady: &Freq<P>,
    points: &[Freq<P>],
    mark: &str,
    phase: bool,
) -> Res {
    let (g_r, g_a) = (steady.yaw_rate.gain, steady.lateral_accel.gain);
    let yaw = |p: &Freq<P>| {
        if phase {
            p.yaw_rate.phase.to_degrees()
        } else {
            p.yaw_rate.gain / g_r
        }
    };
    let ay = |p: &Freq<P>| {
        if phase {
            p.lateral_accel.phase.to_degrees()
        } else {
            p.lateral_accel.gain / g_a
        }
    };
    let (title, y) = if phase {
        ("ISO 7401 frequency response: phase", "phase (deg)")
    } else {
        (
            "ISO 7401 frequency response: gain over the steady gain",
            "gain / steady gain",
        )
    };
    chart(
        out,
        title,
        "frequency (Hz)",
        y,
        vec![
            ("yaw rate (linearised)".into(), pick_freq(curve, &yaw)),
            (
                "lateral acceleration (linearised)".into(),
                pick_freq(curve, &ay),
            ),
        ],
        vec![
            (format!("yaw rate, {mark}"), pick_freq(points, &yaw)),
            (
                format!("lateral acceleration, {mark}"),
                pick_freq(points, &ay),
            ),
        ],
    )
}

/// ISO 7401's frequency-response curves: the yaw-rate and lateral-acceleration
/// gains (over their steady values) and phases against frequency, from the
/// linearisation `lin` to 2 Hz (or the highest point), with `points` marked
/// (labelled as sine runs when `measured`); written as [`write_all`] writes.
pub fn stage_frequency<M: crate::car::Model<N>, const N: usize>(
    lin: &Linearised<M, N>,
    points: &[Freq<M::P>],
    measured: bool,
    dir: &Path,
    out: &mut Outputs,
) -> Result<Vec<PathBuf>, Error> {
    let top = points.iter().map(|p| p.frequency).fold(2.0, f64::max);
    let (curve, steady) = frequency_curve(lin, top)?;
    let mark = if measured { "sine run" } else { "asked" };
    let gains = |out: &mut String| frequency_chart(out, &curve, &steady, points, mark, false);
    let phases = |out: &mut String| frequency_chart(out, &curve, &steady, points, mark, true);
    stage_files(
        dir,
        vec![
            (FREQUENCY_FILES[0], Box::new(gains)),
            (FREQUENCY_FILES[1], Box::new(phases)),
        ],
        out,
    )
}

/// [`stage_frequency`] and commit: whole files or none.
pub fn write_frequency<M: crate::car::Model<N>, const N: usize>(
    lin: &Linearised<M, N>,
    points: &[Freq<M::P>],
    measured: bool,
    dir: &Path,
) -> Result<Vec<PathBuf>, Error> {
    let mut out = Outputs::default();
    stage_frequency(lin, points, measured, dir, &mut out)?;
    out.commit()
}

/// The study's ISO 4138 curve: the constant-speed circle to 12 m/s² or the
/// grip limit.
fn study_circular(s: &Study, out: &mut String) -> Res {
    let car = s.vehicle;
    let at = |ay: f64| crate::circular::at_lateral_accel(&car, ay);
    let marked: Vec<SteadyCircle> = s.standard.circular.iter().copied().collect();
    let top = [at(12.0)]
        .into_iter()
        .filter_map(Result::ok)
        .collect::<Vec<_>>();
    let reach: Vec<SteadyCircle> = if top.is_empty() {
        span(0.2, 12.0, 59)
            .into_iter()
            .map_while(|ay| at(ay).ok())
            .collect()
    } else {
        top
    };
    let curve = circle_curve(&at, &reach);
    let l = car.lf + car.lr;
    let neutral = |p: &SteadyCircle| l * p.lateral_accel / (p.speed * p.speed);
    circle_steer_chart(out, &curve, &marked, "constant speed", &neutral)
}

/// The study's ISO 7401 curves, with its 1° sine run at 1 Hz marked.
fn study_frequency(s: &Study, out: &mut String, phase: bool) -> Res {
    let marked: Vec<Freq> = (s.standard.frequency.iter())
        .map(|p| {
            let r = |x: &crate::frequency::Response| crate::transfer::Response {
                gain: x.gain,
                phase: x.phase,
                d_gain: x.d_gain,
                d_phase: x.d_phase,
            };
            Freq {
                frequency: p.frequency,
                yaw_rate: r(&p.yaw_rate),
                lateral_accel: r(&p.lateral_accel),
            }
        })
        .collect();
    match crate::transfer::Linearised::of(&s.vehicle) {
        Ok(lin) => {
            let (curve, steady) = frequency_curve(&lin, 2.0)?;
            frequency_chart(out, &curve, &steady, &marked, "1° sine run", phase)
        }
        Err(e) => chart(
            out,
            &format!("ISO 7401: not run ({e})"),
            "frequency (Hz)",
            "",
            vec![],
            vec![],
        ),
    }
}

fn study_gain(s: &Study, out: &mut String) -> Res {
    study_frequency(s, out, false)
}

fn study_phase(s: &Study, out: &mut String) -> Res {
    study_frequency(s, out, true)
}

/// FMVSS 126's yaw-rate ratios against the steering-wheel amplitude, with
/// the limits.
fn dwell_chart<C>(out: &mut String, runs: &[crate::sine_dwell::Run<C>], steer_ratio: f64) -> Res {
    let amp = |r: &crate::sine_dwell::Run<C>| r.amplitude.to_degrees();
    let ends = runs.first().zip(runs.last()).map(|(a, b)| (amp(a), amp(b)));
    let limit = |y: f64| ends.map_or(vec![], |(a, b)| vec![(a, y), (b, y)]);
    chart(
        out,
        &format!(
            "FMVSS 126 sine with dwell (steer ratio {}): yaw-rate ratios",
            crate::error::num(steer_ratio)
        ),
        "steering-wheel amplitude (deg)",
        "yaw rate / peak yaw rate",
        vec![
            (
                "at 1 s after the steer".into(),
                runs.iter().map(|r| (amp(r), r.ratio_1s)).collect(),
            ),
            (
                "at 1.75 s".into(),
                runs.iter().map(|r| (amp(r), r.ratio_175s)).collect(),
            ),
            ("limit at 1 s (0.35)".into(), limit(0.35)),
            ("limit at 1.75 s (0.20)".into(), limit(0.20)),
        ],
        vec![
            (
                "run".into(),
                runs.iter().map(|r| (amp(r), r.ratio_1s)).collect(),
            ),
            (
                "run".into(),
                runs.iter().map(|r| (amp(r), r.ratio_175s)).collect(),
            ),
        ],
    )
}

fn study_dwell(s: &Study, out: &mut String) -> Res {
    let runs = s.standard.dwell.as_ref().map_or(&[][..], |d| &d.runs[..]);
    dwell_chart(out, runs, 16.0)
}

/// The files [`write_dwell`] writes.
pub const DWELL_FILES: [&str; 1] = ["fmvss126_ratios.svg"];

/// FMVSS 126's yaw-rate ratios of a series against the amplitude, with the
/// limits; written as [`write_all`] writes.
pub fn stage_dwell<C>(
    series: &crate::sine_dwell::Series<C>,
    steer_ratio: f64,
    dir: &Path,
    out: &mut Outputs,
) -> Result<Vec<PathBuf>, Error> {
    let draw = |out: &mut String| dwell_chart(out, &series.runs, steer_ratio);
    stage_files(dir, vec![(DWELL_FILES[0], Box::new(draw))], out)
}

/// [`stage_dwell`] and commit: whole files or none.
pub fn write_dwell<C>(
    series: &crate::sine_dwell::Series<C>,
    steer_ratio: f64,
    dir: &Path,
) -> Result<Vec<PathBuf>, Error> {
    let mut out = Outputs::default();
    stage_dwell(series, steer_ratio, dir, &mut out)?;
    out.commit()
}

fn loads(tir: &crate::tir::TirFile) -> [f64; 3] {
    let f = tir.mf61.fnomin;
    [0.5 * f, f, 1.5 * f]
}

/// A pure-slip curve at the three loads: `at(point, x)` places `x` in the
/// operating point, `pick` takes the force, `x` spans the file's range
/// (within `±limit`) and is plotted scaled by `shown`.
#[allow(clippy::too_many_arguments)]
fn pure_slip(
    tir: &crate::tir::TirFile,
    q: &crate::mf61::Point,
    out: &mut String,
    range: (Option<f64>, Option<f64>),
    limit: f64,
    at: fn(crate::mf61::Point, f64) -> crate::mf61::Point,
    pick: fn(&crate::mf61::Forces) -> f64,
    shown: f64,
    labels: (&str, &str, &str),
) -> Res {
    let xs = span(
        range.0.unwrap_or(-limit).max(-limit),
        range.1.unwrap_or(limit).min(limit),
        120,
    );
    let curves = loads(tir)
        .iter()
        .map(|&fz| {
            let p = (xs.iter())
                .map(|&x| {
                    (
                        x * shown,
                        pick(&crate::mf61::forces(
                            &tir.mf61,
                            &at(crate::mf61::Point { fz, ..*q }, x),
                        )),
                    )
                })
                .collect();
            (format!("Fz = {:.0} N", fz), p)
        })
        .collect();
    tyre_chart(out, labels.0, labels.1, labels.2, curves)
}

fn tyre_fy_alpha(tir: &crate::tir::TirFile, q: &crate::mf61::Point, out: &mut String) -> Res {
    pure_slip(
        tir,
        q,
        out,
        tir.ranges.alpha,
        0.3,
        |p, a| crate::mf61::Point {
            alpha: a,
            kappa: 0.0,
            ..p
        },
        |f| f.fy0,
        180.0 / std::f64::consts::PI,
        (
            "MF 6.1: lateral force, pure slip",
            "slip angle α (deg)",
            "Fy0 (N)",
        ),
    )
}

fn tyre_fx_kappa(tir: &crate::tir::TirFile, q: &crate::mf61::Point, out: &mut String) -> Res {
    pure_slip(
        tir,
        q,
        out,
        tir.ranges.kappa,
        0.5,
        |p, k| crate::mf61::Point {
            kappa: k,
            alpha: 0.0,
            ..p
        },
        |f| f.fx0,
        1.0,
        (
            "MF 6.1: longitudinal force, pure slip",
            "longitudinal slip κ",
            "Fx0 (N)",
        ),
    )
}

fn tyre_ellipse(tir: &crate::tir::TirFile, q: &crate::mf61::Point, out: &mut String) -> Res {
    let (lo, hi) = tir.ranges.kappa;
    let kappas = span(
        lo.unwrap_or(-0.5).max(-0.5),
        hi.unwrap_or(0.5).min(0.5),
        160,
    );
    let curves = [0.02, 0.05, 0.1, 0.2]
        .iter()
        .map(|&a: &f64| {
            let p = kappas
                .iter()
                .map(|&k| {
                    let f = crate::mf61::forces(
                        &tir.mf61,
                        &crate::mf61::Point {
                            kappa: k,
                            alpha: a,
                            ..*q
                        },
                    );
                    (f.fx, f.fy)
                })
                .collect();
            (format!("α = {:.0}°", a.to_degrees()), p)
        })
        .collect();
    tyre_chart(
        out,
        &format!("MF 6.1: combined slip at Fz = {:.0} N (κ swept)", q.fz),
        "Fx (N)",
        "Fy (N)",
        curves,
    )
}
