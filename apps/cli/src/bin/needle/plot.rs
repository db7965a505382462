//! PNG plots of needle runs (plotters, bundled DejaVu Sans font).

use std::path::Path;

use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use steer::framework::Trajectory;

use steer_cli::font::register_font;

type Chart2d<'a, 'b> =
    ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// The legend box every chart here uses.
fn legend<'a>(chart: &mut Chart2d<'a, 'a>) -> anyhow::Result<()> {
    chart
        .configure_series_labels()
        .border_style(BLACK)
        .background_style(WHITE.mix(0.9))
        .draw()?;
    Ok(())
}

/// The target (grey, `width` px) and the needle tip (blue) with their legend.
fn target_and_tip<'a>(
    chart: &mut Chart2d<'a, 'a>,
    target: Vec<(f64, f64)>,
    actual: Vec<(f64, f64)>,
    width: u32,
) -> anyhow::Result<()> {
    chart
        .draw_series(LineSeries::new(target, BLACK.mix(0.5).stroke_width(width)))?
        .label("target")
        .legend(move |(x, y)| {
            PathElement::new(
                vec![(x, y), (x + 20, y)],
                BLACK.mix(0.5).stroke_width(width),
            )
        });
    chart
        .draw_series(LineSeries::new(actual, BLUE.stroke_width(1)))?
        .label("needle tip")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLUE.stroke_width(2)));
    legend(chart)
}

/// A projected curve, mm.
type Curve = Vec<(f64, f64)>;

/// The target's and the true tip's x-z projections, mm.
fn target_and_actual_xz(samples: &[steer::apps::needle::TrackSample]) -> (Curve, Curve) {
    let xz = |p: &[f64; 3]| (p[0] * 1e3, p[2] * 1e3);
    (
        samples.iter().map(|s| xz(&s.target)).collect(),
        samples.iter().map(|s| xz(&s.actual)).collect(),
    )
}

fn bounds(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
        (a.min(v), b.max(v))
    });
    let pad = ((hi - lo) * 0.08).max(0.5);
    (lo - pad, hi + pad)
}

/// The S-turn demo: needle path in the insertion plane, and heading/field angles against time.
pub(crate) fn s_turn(path: &Path, traj: &Trajectory<9>, kappa: f64) -> anyhow::Result<()> {
    register_font()?;
    let root = BitMapBackend::new(path, (1200, 560)).into_drawing_area();
    root.fill(&WHITE)?;
    let (left, right) = root.split_horizontally(520);

    // path, equal axes (mm)
    let xs: Vec<(f64, f64)> = traj
        .states
        .iter()
        .map(|s| (s[0] * 1e3, s[1] * 1e3))
        .collect();
    let (y_lo, y_hi) = bounds(xs.iter().map(|p| p.1));
    let max_x = xs.iter().map(|p| p.0.abs()).fold(0.0, f64::max);
    let half = (1.5 * max_x).max(10.0);
    let mut chart = ChartBuilder::on(&left)
        .caption(format!("Needle path (κ = {kappa} 1/m)"), ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(55)
        .build_cartesian_2d(-half..half, y_lo..y_hi)?;
    chart
        .configure_mesh()
        .x_desc("x [mm]")
        .y_desc("y [mm]")
        .x_label_formatter(&|v| format!("{v:.1}"))
        .y_label_formatter(&|v| format!("{v:.0}"))
        .draw()?;
    chart
        .draw_series(LineSeries::new(xs.iter().copied(), BLUE.stroke_width(2)))?
        .label("ball joint p")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLUE.stroke_width(2)));
    // field direction every ~3 s, as short red segments
    let every = (traj.len() / 9).max(1);
    let arrow_mm = (y_hi - y_lo) * 0.06;
    chart
        .draw_series(traj.states.iter().step_by(every).map(|s| {
            let (x, y) = (s[0] * 1e3, s[1] * 1e3);
            PathElement::new(
                vec![(x, y), (x + s[6] * arrow_mm, y + s[7] * arrow_mm)],
                RED.stroke_width(2),
            )
        }))?
        .label("field direction B")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RED.stroke_width(2)));
    legend(&mut chart)?;

    // angles against time (degrees from −y)
    let deg = |x: f64, y: f64| x.atan2(-y).to_degrees();
    let heading: Vec<(f64, f64)> = traj
        .times
        .iter()
        .zip(&traj.states)
        .map(|(t, s)| (*t, deg(s[3], s[4])))
        .collect();
    let field: Vec<(f64, f64)> = traj
        .times
        .iter()
        .zip(&traj.states)
        .map(|(t, s)| (*t, deg(s[6], s[7])))
        .collect();
    let (a_lo, a_hi) = bounds(heading.iter().chain(&field).map(|p| p.1));
    let t_end = traj.times.last().copied().unwrap_or(1.0);
    let mut chart = ChartBuilder::on(&right)
        .caption("Heading and field angle", ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(55)
        .build_cartesian_2d(0.0..t_end, a_lo..a_hi)?;
    chart
        .configure_mesh()
        .x_desc("time [s]")
        .y_desc("angle from -y [deg]")
        .y_label_formatter(&|v| format!("{v:.0}"))
        .draw()?;
    chart
        .draw_series(LineSeries::new(heading, BLUE.stroke_width(2)))?
        .label("wire heading h_w")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLUE.stroke_width(2)));
    chart
        .draw_series(LineSeries::new(field, RED.stroke_width(2)))?
        .label("field B")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RED.stroke_width(2)));
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .border_style(BLACK)
        .background_style(WHITE.mix(0.9))
        .draw()?;
    root.present()?;
    Ok(())
}

/// A sweep: κ error (%) and RMS position error (mm) per sweep point.
pub(crate) fn sweep(
    path: &Path,
    name: &str,
    reports: &[(String, steer::apps::thesis::Table21Report)],
) -> anyhow::Result<()> {
    register_font()?;
    let root = BitMapBackend::new(path, (1100, 450)).into_drawing_area();
    root.fill(&WHITE)?;
    let (left, right) = root.split_horizontally(550);
    let n = reports.len();
    let series = [
        (
            "κ error [%] (thesis ≤ 0.62)",
            reports
                .iter()
                .map(|(_, r)| r.parameter_error_percent)
                .collect::<Vec<_>>(),
            &left,
            BLUE,
        ),
        (
            "RMS position error [mm]",
            reports
                .iter()
                .map(|(_, r)| r.rms_position_error_mm)
                .collect::<Vec<_>>(),
            &right,
            RED,
        ),
    ];
    for (title, values, area, color) in series {
        let top = values.iter().copied().fold(0.0, f64::max).max(1e-6) * 1.15;
        let mut chart = ChartBuilder::on(area)
            .caption(format!("sweep {name}: {title}"), ("sans-serif", 18))
            .margin(12)
            .x_label_area_size(60)
            .y_label_area_size(60)
            .build_cartesian_2d((0..n).into_segmented(), 0.0..top)?;
        let labels: Vec<String> = reports.iter().map(|(l, _)| l.clone()).collect();
        chart
            .configure_mesh()
            .x_desc(name)
            .x_label_formatter(&|v| match v {
                SegmentValue::CenterOf(i) | SegmentValue::Exact(i) => {
                    labels.get(*i).cloned().unwrap_or_default()
                }
                SegmentValue::Last => String::new(),
            })
            .y_label_formatter(&|v| format!("{v:.3}"))
            .draw()?;
        chart.draw_series(values.iter().enumerate().map(|(i, v)| {
            let mut bar = Rectangle::new(
                [
                    (SegmentValue::Exact(i), 0.0),
                    (SegmentValue::Exact(i + 1), *v),
                ],
                color.filled(),
            );
            bar.set_margin(0, 0, 8, 8);
            bar
        }))?;
    }
    root.present()?;
    Ok(())
}

/// A tracking run: target against actual path (x–z projection) and error against time.
pub(crate) fn track(path: &Path, report: &steer::apps::needle::TrackReport) -> anyhow::Result<()> {
    register_font()?;
    let root = BitMapBackend::new(path, (1200, 560)).into_drawing_area();
    root.fill(&WHITE)?;
    let (left, right) = root.split_horizontally(560);
    let (target, actual) = target_and_actual_xz(&report.samples);
    let (x_lo, x_hi) = bounds(target.iter().chain(&actual).map(|p| p.0));
    let (z_lo, z_hi) = bounds(target.iter().chain(&actual).map(|p| p.1));
    let mut chart = ChartBuilder::on(&left)
        .caption(
            format!(
                "{}: target vs actual (x-z)",
                report.config.trajectory.name()
            ),
            ("sans-serif", 20),
        )
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(55)
        .build_cartesian_2d(x_lo..x_hi, z_lo..z_hi)?;
    chart
        .configure_mesh()
        .x_desc("x [mm]")
        .y_desc("z [mm]")
        .draw()?;
    target_and_tip(&mut chart, target, actual, 2)?;
    let err: Vec<(f64, f64)> = report.samples.iter().map(|s| (s.t, s.error_mm)).collect();
    let top = err.iter().map(|e| e.1).fold(0.0, f64::max).max(0.01) * 1.1;
    let t_end = report.duration_s.max(1.0);
    let mut chart = ChartBuilder::on(&right)
        .caption("position error", ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(55)
        .build_cartesian_2d(0.0..t_end, 0.0..top)?;
    chart
        .configure_mesh()
        .x_desc("time [s]")
        .y_desc("|p - p_d| [mm]")
        .y_label_formatter(&|v| format!("{v:.2}"))
        .draw()?;
    chart.draw_series(LineSeries::new(err, RED.stroke_width(2)))?;
    root.present()?;
    Ok(())
}

/// A planned path: the x-z and y-z projections with the obstacles (their outlines), the entry
/// and the target.
pub(crate) fn plan(path: &Path, plan: &steer::controllers::planner::Plan) -> anyhow::Result<()> {
    use steer::controllers::paths::Path as _;
    register_font()?;
    let curve = plan.path()?;
    let n = (curve.length() / 5e-4).ceil().max(2.0) as usize;
    let points: Vec<[f64; 3]> = (0..=n)
        .map(|k| {
            let p = curve.at(curve.length() * k as f64 / n as f64).p * 1e3;
            [p[0], p[1], p[2]]
        })
        .collect();
    let root = BitMapBackend::new(path, (1200, 600)).into_drawing_area();
    root.fill(&WHITE)?;
    let (left, right) = root.split_horizontally(600);
    let obstacles = &plan.request.obstacles;
    for (area, axis, name) in [(&left, 0usize, "x"), (&right, 1usize, "y")] {
        let extent =
            points
                .iter()
                .map(|p| (p[axis], p[axis], p[2], p[2]))
                .chain(obstacles.iter().map(|o| {
                    let (c, r) = (o.center_m.map(|v| v * 1e3), o.radius_m * 1e3);
                    (c[axis] - r, c[axis] + r, c[2] - r, c[2] + r)
                }));
        let (mut a_lo, mut a_hi, mut z_lo, mut z_hi) = (
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        );
        for (a0, a1, z0, z1) in extent {
            (a_lo, a_hi, z_lo, z_hi) = (a_lo.min(a0), a_hi.max(a1), z_lo.min(z0), z_hi.max(z1));
        }
        // equal scales on both axes so that arcs look like arcs
        let span = (a_hi - a_lo).max(z_hi - z_lo) * 1.1 + 1.0;
        let (a_mid, z_mid) = (0.5 * (a_lo + a_hi), 0.5 * (z_lo + z_hi));
        let mut chart = ChartBuilder::on(area)
            .caption(
                format!("planned path ({name}-z), {:.1} mm", plan.length_m * 1e3),
                ("sans-serif", 20),
            )
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(55)
            .build_cartesian_2d(
                (a_mid - span / 2.0)..(a_mid + span / 2.0),
                (z_mid + span / 2.0)..(z_mid - span / 2.0),
            )?;
        chart
            .configure_mesh()
            .x_desc(format!("{name} [mm]"))
            .y_desc("z [mm] (depth)")
            .draw()?;
        for o in obstacles {
            let (c, r) = (o.center_m.map(|v| v * 1e3), o.radius_m * 1e3);
            let outline: Vec<(f64, f64)> = (0..=72)
                .map(|k| {
                    let th = std::f64::consts::TAU * f64::from(k) / 72.0;
                    (c[axis] + r * th.cos(), c[2] + r * th.sin())
                })
                .collect();
            chart.draw_series(std::iter::once(Polygon::new(outline, RED.mix(0.25))))?;
        }
        chart
            .draw_series(LineSeries::new(
                points.iter().map(|p| (p[axis], p[2])),
                BLUE.stroke_width(2),
            ))?
            .label("path")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLUE.stroke_width(2)));
        let target = plan.request.target_m.map(|v| v * 1e3);
        let entry = plan.entry_m.map(|v| v * 1e3);
        chart
            .draw_series(std::iter::once(Circle::new(
                (target[axis], target[2]),
                5,
                GREEN.filled(),
            )))?
            .label("target")
            .legend(|(x, y)| Circle::new((x + 10, y), 5, GREEN.filled()));
        chart
            .draw_series(std::iter::once(TriangleMarker::new(
                (entry[axis], entry[2]),
                7,
                BLACK.filled(),
            )))?
            .label("entry")
            .legend(|(x, y)| TriangleMarker::new((x + 10, y), 6, BLACK.filled()));
        legend(&mut chart)?;
    }
    root.present()?;
    Ok(())
}

/// Table 3.2: per scenario, the target and the needle of seed 1 (x-z, depth downward) and the
/// error of every seed against time with the thesis's average.
pub(crate) fn table32(
    path: &Path,
    report: &steer::apps::thesis::Table32Report,
) -> anyhow::Result<()> {
    register_font()?;
    let root = BitMapBackend::new(path, (1500, 900)).into_drawing_area();
    root.fill(&WHITE)?;
    let (top, bottom) = root.split_vertically(480);
    let tops = top.split_evenly((1, 3));
    let bottoms = bottom.split_evenly((1, 3));
    for (k, row) in report.rows.iter().enumerate() {
        let Some(first) = row.runs.first() else {
            continue;
        };
        let (target, actual) = target_and_actual_xz(&first.samples);
        let (x_lo, x_hi) = bounds(target.iter().chain(&actual).map(|p| p.0));
        let (z_lo, z_hi) = bounds(target.iter().chain(&actual).map(|p| p.1));
        let span = (x_hi - x_lo).max(z_hi - z_lo);
        let (xm, zm) = (0.5 * (x_lo + x_hi), 0.5 * (z_lo + z_hi));
        let mut chart = ChartBuilder::on(&tops[k])
            .caption(
                format!("{} (seed 1)", row.trajectory.name()),
                ("sans-serif", 20),
            )
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(50)
            .build_cartesian_2d(
                (xm - span / 2.0)..(xm + span / 2.0),
                (zm + span / 2.0)..(zm - span / 2.0),
            )?;
        chart
            .configure_mesh()
            .x_desc("x [mm]")
            .y_desc("z [mm] (depth)")
            .draw()?;
        target_and_tip(&mut chart, target, actual, 3)?;
        let t_end = first.duration_s.max(1.0);
        let top_err = row
            .runs
            .iter()
            .flat_map(|r| r.samples.iter().map(|s| s.error_mm))
            .fold(row.thesis_mm[2], f64::max)
            * 1.05;
        let mut chart = ChartBuilder::on(&bottoms[k])
            .caption(
                format!(
                    "error, {} seeds: avg {:.2} mm (thesis {:.2})",
                    row.runs.len(),
                    row.avg_mm.mean,
                    row.thesis_mm[0]
                ),
                ("sans-serif", 18),
            )
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(50)
            .build_cartesian_2d(0.0..t_end, 0.0..top_err)?;
        chart
            .configure_mesh()
            .x_desc("time [s]")
            .y_desc("|p - p_d| [mm]")
            .draw()?;
        for r in &row.runs {
            chart.draw_series(LineSeries::new(
                r.samples.iter().map(|s| (s.t, s.error_mm)),
                RED.mix(0.35),
            ))?;
        }
        chart
            .draw_series(LineSeries::new(
                [(0.0, row.thesis_mm[0]), (t_end, row.thesis_mm[0])],
                BLACK.stroke_width(2),
            ))?
            .label("thesis average")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(2)));
        chart
            .draw_series(LineSeries::new(
                [(0.0, row.avg_mm.mean), (t_end, row.avg_mm.mean)],
                BLUE.stroke_width(2),
            ))?
            .label("our average")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLUE.stroke_width(2)));
        legend(&mut chart)?;
    }
    root.present()?;
    Ok(())
}
