//! `trepan skull-map`: one drawn mouse skull seen from above in stereotaxic coordinates: the
//! bone's thickness (colour), the open sutures (dark), the superior sagittal sinus's strip
//! (hatched) and the window's groove (the circle ± the burr's radius, where the trial's
//! placement put it).

use std::path::Path;

use anyhow::{Context, ensure};
use plotters::prelude::*;
use trepan::scenario::Scenario;
use trepan_sim::settings::SpecimenKind;
use trepan_sim::skull::{BEHIND_LAMBDA_M, FRONT_M, HALF_WIDTH_M, Skull, SkullTissue};
use trepan_sim::specimen::SpecimenParams;
use trepan_sim::streams::Streams;

use crate::cli::SkullMapArgs;
use crate::files::write_atomically;
use crate::spline_figure::register_font;

/// Map cells per millimetre.
const CELLS_PER_MM: f64 = 40.0;

pub fn run(args: &SkullMapArgs) -> anyhow::Result<()> {
    let scenario = Scenario::load(&args.scenario)?;
    ensure!(
        scenario.specimen.kind == SpecimenKind::MouseSkull,
        "{}: specimen.kind is \"{}\"; a skull map needs \"mouse_skull\"",
        args.scenario.display(),
        scenario.specimen.kind.name()
    );
    // The trial's own draw.
    let sim = scenario.sim_scenario();
    let SpecimenParams::Skull(params) = SpecimenParams::draw(&sim, &Streams::of(&sim, args.seed))
    else {
        unreachable!("a mouse_skull scenario draws a skull");
    };
    let skull = Skull::new(params);
    let radius = scenario.planner.radius_mm * 1e-3;
    let burr = scenario.sim.burr_radius_mm * 1e-3;
    register_font()?;
    write_atomically(&args.out, |tmp| {
        draw(tmp, &skull, radius, burr, &args.scenario)
    })
    .with_context(|| format!("cannot write {}", args.out.display()))?;
    let p = skull.params();
    println!(
        "wrote {}: bregma-lambda {:.2} mm, parietal {:.0} um, bone {:.0} um under the circle's centre (ML {:.2}, AP {:.2} mm)",
        args.out.display(),
        p.bregma_lambda_m * 1e3,
        p.parietal_thickness_m * 1e6,
        skull.centre_thickness_m() * 1e6,
        (p.window_ml_m + p.offset_ml_m) * 1e3,
        (p.window_ap_m + p.offset_ap_m) * 1e3,
    );
    Ok(())
}

fn draw(
    path: &Path,
    skull: &Skull,
    radius_m: f64,
    burr_m: f64,
    scenario: &Path,
) -> anyhow::Result<()> {
    let p = skull.params();
    let (m0, m1) = (-HALF_WIDTH_M * 1e3, HALF_WIDTH_M * 1e3);
    let (a0, a1) = (-(p.bregma_lambda_m + BEHIND_LAMBDA_M) * 1e3, FRONT_M * 1e3);
    let (lo_um, hi_um) = (p.min_thickness_m * 1e6, p.max_thickness_m * 1e6);
    // Equal scales along ML and AP: the map's plotting area is 686 px wide (760 less the
    // label area and margins), and the caption, labels and margins take 94 px of height.
    let height = (686.0 * (a1 - a0) / (m1 - m0)).round() as u32 + 94;
    let root = BitMapBackend::new(path, (860, height)).into_drawing_area();
    root.fill(&WHITE)?;
    let (map, bar) = root.split_horizontally(760);
    let mut chart = ChartBuilder::on(&map)
        .caption(
            format!(
                "{}: bone thickness (µm), sutures, sinus, groove",
                scenario.display()
            ),
            ("sans-serif", 18),
        )
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d(m0..m1, a0..a1)?;
    chart
        .configure_mesh()
        .x_desc("ML from bregma (mm, + right)")
        .y_desc("AP from bregma (mm, + anterior)")
        .disable_mesh()
        .draw()?;
    let step = 1.0 / CELLS_PER_MM;
    let cells = |lo: f64, hi: f64| ((hi - lo) * CELLS_PER_MM).ceil() as usize;
    let (nm, na) = (cells(m0, m1), cells(a0, a1));
    let colour = |t_um: f64| ramp(((t_um - lo_um) / (hi_um - lo_um)).clamp(0.0, 1.0));
    chart.draw_series(
        (0..nm)
            .flat_map(|i| (0..na).map(move |j| (i, j)))
            .map(|(i, j)| {
                let (m, a) = (m0 + (i as f64 + 0.5) * step, a0 + (j as f64 + 0.5) * step);
                let (mm, am) = (m * 1e-3, a * 1e-3);
                let fill = if skull.sinus_clearance(mm) < 0.0 && (i + j) % 4 < 2 {
                    RGBColor(150, 30, 40)
                } else if skull.tissue_at(mm, am) == SkullTissue::Suture {
                    RGBColor(30, 30, 30)
                } else {
                    colour(skull.thickness_at(mm, am) * 1e6)
                };
                Rectangle::new(
                    [
                        (m - 0.5 * step, a - 0.5 * step),
                        (m + 0.5 * step, a + 0.5 * step),
                    ],
                    fill.filled(),
                )
            }),
    )?;
    // The groove: the circle about the placed centre, ± the burr's radius.
    let (cm, ca) = (
        (p.window_ml_m + p.offset_ml_m) * 1e3,
        (p.window_ap_m + p.offset_ap_m) * 1e3,
    );
    for r in [radius_m - burr_m, radius_m + burr_m] {
        chart.draw_series(std::iter::once(PathElement::new(
            (0..=360)
                .map(|k| {
                    let t = (k as f64).to_radians();
                    (cm + r * 1e3 * t.cos(), ca + r * 1e3 * t.sin())
                })
                .collect::<Vec<_>>(),
            WHITE.stroke_width(2),
        )))?;
    }
    chart.draw_series([
        Circle::new((0.0, 0.0), 4, RED.filled()),
        Circle::new((0.0, -p.bregma_lambda_m * 1e3), 4, RED.filled()),
    ])?;
    // The colour bar.
    let mut scale = ChartBuilder::on(&bar)
        .margin_top(40)
        .margin_bottom(52)
        .y_label_area_size(50)
        .build_cartesian_2d(0.0..1.0, lo_um..hi_um)?;
    scale
        .configure_mesh()
        .disable_x_axis()
        .disable_mesh()
        .y_desc("µm")
        .draw()?;
    let rows = 200;
    scale.draw_series((0..rows).map(|k| {
        let (t0, t1) = (
            lo_um + (hi_um - lo_um) * k as f64 / rows as f64,
            lo_um + (hi_um - lo_um) * (k + 1) as f64 / rows as f64,
        );
        Rectangle::new([(0.0, t0), (1.0, t1)], colour(0.5 * (t0 + t1)).filled())
    }))?;
    root.present()?;
    Ok(())
}

/// A perceptual ramp from dark blue (thin) through green to yellow (thick), f in [0, 1].
fn ramp(f: f64) -> RGBColor {
    const STOPS: [[f64; 3]; 5] = [
        [68.0, 1.0, 84.0],
        [59.0, 82.0, 139.0],
        [33.0, 145.0, 140.0],
        [94.0, 201.0, 98.0],
        [253.0, 231.0, 37.0],
    ];
    let x = f * (STOPS.len() - 1) as f64;
    let k = (x.floor() as usize).min(STOPS.len() - 2);
    let t = x - k as f64;
    let c = |i: usize| (STOPS[k][i] + (STOPS[k + 1][i] - STOPS[k][i]) * t).round() as u8;
    RGBColor(c(0), c(1), c(2))
}
