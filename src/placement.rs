//! `trepan placement`: what the clamp and the operator do to the shell's heights along the
//! circle. The spread (highest minus lowest point of the shell under the circle) is what the
//! planner's common start height turns into waiting and into rubbing at the points finished
//! first. Draws the spread against the tilt for a few placement errors on the nominal egg held
//! as the scenario holds it, and the spread of the eggs a batch of the scenario would drill.

use std::io::Write;
use std::path::Path;

use anyhow::{Context, ensure};
use plotters::prelude::*;
use trepan::scenario::Scenario;
use trepan_sim::egg::{Egg, EggParams};
use trepan_sim::specimen::Placement;
use trepan_sim::streams::Streams;
use trepan_sim::trial::trial_seed;

use crate::cli::PlacementArgs;
use crate::files::write_atomically;
use crate::spline_figure::register_font;

/// Placement errors of the curves, millimetres (opposite the tilt's direction).
const OFFSETS_MM: [f64; 4] = [0.0, 1.0, 2.0, 3.0];
/// Tilts of the curves, degrees.
const TILT_MAX_DEG: f64 = 12.0;

/// The spread along a circle of `radius_m` of the nominal egg held `clamp_m` above its lower
/// pole, tilted `tilt_deg` toward +x, the circle `offset_mm` toward −x of the clamp's axis: the
/// tilt carries the apex away from the circle, so the two add.
fn nominal_spread(radius_m: f64, clamp_m: f64, tilt_deg: f64, offset_mm: f64) -> Option<Placement> {
    let egg = Egg::new(EggParams {
        tilt_y_rad: tilt_deg.to_radians(),
        // The clamp's axis from the circle's centre.
        offset_x_m: offset_mm * 1e-3,
        clamp_height_m: clamp_m,
        ..EggParams::nominal()
    });
    Placement::of(&egg, radius_m)
}

/// Runs the command.
pub fn run(args: &PlacementArgs) -> anyhow::Result<()> {
    let scenario = Scenario::load(&args.scenario)?;
    ensure!(args.trials > 0, "--trials must be at least 1");
    let radius = scenario.planner.radius_mm * 1e-3;
    let clamp = scenario.egg.clamp_height_mm * 1e-3;
    let sim = scenario.sim_scenario();
    let drawn: Vec<(EggParams, Placement)> = (0..args.trials)
        .filter_map(|k| {
            // The egg trial k of a batch draws.
            let seed = trial_seed(scenario.trials.seed, k);
            let params = EggParams::draw(&scenario.egg, &Streams::of(&sim, seed));
            Placement::of(&Egg::new(params), radius).map(|p| (params, p))
        })
        .collect();
    ensure!(
        !drawn.is_empty(),
        "no drawn egg lies under the whole circle"
    );
    let mut spreads: Vec<f64> = drawn.iter().map(|(_, p)| p.height_spread_m * 1e3).collect();
    spreads.sort_by(f64::total_cmp);
    let at = |q: f64| spreads[((spreads.len() - 1) as f64 * q).round() as usize];
    let mean = spreads.iter().sum::<f64>() / spreads.len() as f64;
    let v0 = scenario.planner.v0_um_per_s * 1e-3;
    println!(
        "{} eggs of {}: height spread along the {} mm circle: mean {mean:.2} mm, median {:.2}, p90 {:.2}, max {:.2} mm (at v0 = {} µm/s the last point starts {:.1} min after the first on average)",
        spreads.len(),
        args.scenario.display(),
        scenario.planner.radius_mm,
        at(0.5),
        at(0.9),
        at(1.0),
        scenario.planner.v0_um_per_s,
        mean / v0 / 60.0
    );
    if let Some(csv) = &args.csv {
        write_atomically(csv, |tmp| {
            let mut f = std::io::BufWriter::new(std::fs::File::create(tmp)?);
            writeln!(f, "kind,tilt_deg,offset_mm,apex_offset_mm,height_spread_mm")?;
            for &d in &OFFSETS_MM {
                for k in 0..=48 {
                    let tilt = TILT_MAX_DEG * k as f64 / 48.0;
                    if let Some(p) = nominal_spread(radius, clamp, tilt, d) {
                        writeln!(
                            f,
                            "nominal,{tilt},{d},{},{}",
                            p.apex_offset_m * 1e3,
                            p.height_spread_m * 1e3
                        )?;
                    }
                }
            }
            for (e, p) in &drawn {
                writeln!(
                    f,
                    "drawn,{},{},{},{}",
                    e.tilt_rad().to_degrees(),
                    e.offset_x_m.hypot(e.offset_y_m) * 1e3,
                    p.apex_offset_m * 1e3,
                    p.height_spread_m * 1e3
                )?;
            }
            f.flush()?;
            Ok(())
        })
        .with_context(|| format!("cannot write {}", csv.display()))?;
    }
    if let Some(out) = &args.out {
        register_font()?;
        write_atomically(out, |tmp| {
            draw(tmp, radius, clamp, &spreads, &args.scenario)
        })
        .with_context(|| format!("cannot write {}", out.display()))?;
        println!("wrote {}", out.display());
    }
    Ok(())
}

fn draw(
    path: &Path,
    radius: f64,
    clamp: f64,
    spreads: &[f64],
    scenario: &Path,
) -> anyhow::Result<()> {
    let root = BitMapBackend::new(path, (1300, 520)).into_drawing_area();
    root.fill(&WHITE)?;
    let (left, right) = root.split_horizontally(700);
    let curves: Vec<(f64, Vec<(f64, f64)>)> = OFFSETS_MM
        .iter()
        .map(|&d| {
            let points = (0..=48)
                .filter_map(|k| {
                    let tilt = TILT_MAX_DEG * k as f64 / 48.0;
                    nominal_spread(radius, clamp, tilt, d).map(|p| (tilt, p.height_spread_m * 1e3))
                })
                .collect();
            (d, points)
        })
        .collect();
    let top = curves
        .iter()
        .flat_map(|(_, c)| c.iter().map(|p| p.1))
        .fold(1.0_f64, f64::max)
        * 1.05;
    let mut chart = ChartBuilder::on(&left)
        .caption(
            format!(
                "nominal egg, clamp {:.0} mm above its lower pole",
                clamp * 1e3
            ),
            ("sans-serif", 20),
        )
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(55)
        .build_cartesian_2d(0.0..TILT_MAX_DEG, 0.0..top)?;
    chart
        .configure_mesh()
        .x_desc("tilt, carrying the apex away from the circle (deg)")
        .y_desc("height spread along the circle (mm)")
        .label_style(("sans-serif", 15))
        .axis_desc_style(("sans-serif", 16))
        .draw()?;
    let colours = [BLUE, GREEN, RGBColor(240, 140, 20), RED];
    for ((d, points), colour) in curves.into_iter().zip(colours) {
        chart
            .draw_series(LineSeries::new(points, colour.stroke_width(2)))?
            .label(format!("circle {d:.0} mm off the clamp axis"))
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 14, y)], colour.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .label_font(("sans-serif", 15))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()?;
    // The drawn eggs' spreads.
    const BINS: usize = 20;
    let hi = spreads.last().copied().unwrap_or(1.0).max(1e-3) * 1.05;
    let width = hi / BINS as f64;
    let mut counts = [0u32; BINS];
    for &s in spreads {
        counts[((s / width) as usize).min(BINS - 1)] += 1;
    }
    let most = counts.iter().copied().max().unwrap_or(1).max(1);
    let name = scenario
        .file_name()
        .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
    let mut chart = ChartBuilder::on(&right)
        .caption(
            format!("{} eggs drawn by {name}", spreads.len()),
            ("sans-serif", 20),
        )
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(55)
        .build_cartesian_2d(0.0..hi, 0u32..most + 1)?;
    chart
        .configure_mesh()
        .x_desc("height spread along the circle (mm)")
        .y_desc("eggs")
        .label_style(("sans-serif", 15))
        .axis_desc_style(("sans-serif", 16))
        .draw()?;
    chart.draw_series((0..BINS).filter(|&b| counts[b] > 0).map(|b| {
        let x0 = b as f64 * width;
        Rectangle::new(
            [(x0, 0), (x0 + 0.95 * width, counts[b])],
            BLUE.mix(0.7).filled(),
        )
    }))?;
    root.present()?;
    Ok(())
}
