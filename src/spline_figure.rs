//! `trepan spline`: the paper's Fig. 4. n points around the circle at random depths, joined by
//! the constrained spline (never overshoots) and by the periodic cubic spline (does).

use std::f64::consts::TAU;
use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, ensure};
use plotters::prelude::*;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use trepan_core::spline::ClosedSpline;

use crate::cli::SplineArgs;
use crate::files::write_atomically;

/// Both splines through the same random knots, sampled around the circle.
pub struct SplineComparison {
    /// Knot depths, metres.
    pub knots: Vec<f64>,
    /// The constrained spline.
    pub constrained: ClosedSpline,
    /// The periodic cubic spline.
    pub cubic: ClosedSpline,
    /// Sample angles, radians.
    pub angles: Vec<f64>,
}

impl SplineComparison {
    /// Draws `n` depths uniformly in [−depth_m, 0] from `seed`.
    pub fn random(n: usize, depth_m: f64, seed: u64, samples: usize) -> anyhow::Result<Self> {
        ensure!(
            depth_m.is_finite() && depth_m > 0.0,
            "--depth-um must be > 0"
        );
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let knots: Vec<f64> = (0..n)
            .map(|_| -depth_m * rng.random_range(0.0..=1.0))
            .collect();
        Ok(Self {
            constrained: ClosedSpline::constrained(&knots)?,
            cubic: ClosedSpline::periodic_cubic(&knots)?,
            angles: (0..samples)
                .map(|k| TAU * k as f64 / samples as f64)
                .collect(),
            knots,
        })
    }

    fn knot_angle(&self, i: usize) -> f64 {
        TAU * i as f64 / self.knots.len() as f64
    }

    /// The largest distance by which a spline leaves [min, max] of its segments' end depths,
    /// over the samples (metres).
    pub fn overshoot(&self, spline: &ClosedSpline) -> f64 {
        let n = self.knots.len();
        self.angles
            .iter()
            .map(|&angle| {
                let (i, u) = spline.locate(angle);
                let (a, b) = (self.knots[i], self.knots[(i + 1) % n]);
                let z = spline.segment(i).value(u);
                (a.min(b) - z).max(z - a.max(b)).max(0.0)
            })
            .fold(0.0, f64::max)
    }

    /// Writes the CSV: a header, one `knot` row per point, one `sample` row per sample.
    pub fn write_csv(&self, out: &mut impl Write) -> std::io::Result<()> {
        writeln!(out, "kind,angle_rad,z_m,z_constrained_m,z_cubic_m")?;
        for (i, z) in self.knots.iter().enumerate() {
            writeln!(out, "knot,{:.12},{:e},,", self.knot_angle(i), z)?;
        }
        for &angle in &self.angles {
            writeln!(
                out,
                "sample,{angle:.12},,{:e},{:e}",
                self.constrained.eval(angle),
                self.cubic.eval(angle)
            )?;
        }
        Ok(())
    }

    /// Draws the figure to a PNG.
    pub fn draw_png(&self, path: &Path, title: &str) -> anyhow::Result<()> {
        register_font()?;
        let root = BitMapBackend::new(path, (1400, 700)).into_drawing_area();
        root.fill(&WHITE)?;
        let um = |z: f64| z * 1e6;
        let deg = |a: f64| a.to_degrees();
        let all = self
            .angles
            .iter()
            .flat_map(|&a| [self.constrained.eval(a), self.cubic.eval(a)])
            .chain(self.knots.iter().copied());
        let (lo, hi) = all.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), z| {
            (lo.min(um(z)), hi.max(um(z)))
        });
        let span = (hi - lo).max(1.0);
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 26))
            .margin(20)
            .x_label_area_size(50)
            .y_label_area_size(80)
            .build_cartesian_2d(0.0..360.0, (lo - 0.3 * span)..(hi + 0.05 * span))?; // room for the legend
        chart
            .configure_mesh()
            .x_desc("angle around the circle (deg)")
            .y_desc("z (µm)")
            .x_labels(13)
            .label_style(("sans-serif", 18))
            .axis_desc_style(("sans-serif", 20))
            .draw()?;
        // Close each curve by repeating its first sample at 360°.
        let curve = |spline: &ClosedSpline| {
            self.angles
                .iter()
                .chain(std::iter::once(&TAU))
                .map(|&a| (deg(a), um(spline.eval(a))))
                .collect::<Vec<_>>()
        };
        let red = RGBColor(210, 40, 40);
        let green = RGBColor(20, 150, 60);
        let blue = RGBColor(30, 70, 200);
        chart
            .draw_series(LineSeries::new(curve(&self.cubic), red.stroke_width(2)))?
            .label(format!(
                "periodic cubic spline (overshoot {:.1} µm)",
                um(self.overshoot(&self.cubic))
            ))
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 24, y)], red.stroke_width(3)));
        chart
            .draw_series(LineSeries::new(
                curve(&self.constrained),
                green.stroke_width(2),
            ))?
            .label(format!(
                "constrained spline (overshoot {:.1} µm)",
                um(self.overshoot(&self.constrained))
            ))
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 24, y)], green.stroke_width(3)));
        chart
            .draw_series(
                self.knots
                    .iter()
                    .enumerate()
                    .map(|(i, &z)| Circle::new((deg(self.knot_angle(i)), um(z)), 5, blue.filled())),
            )?
            .label(format!("{} trajectory points", self.knots.len()))
            .legend(move |(x, y)| Circle::new((x + 12, y), 5, blue.filled()));
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerRight)
            .label_font(("sans-serif", 18))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()?;
        root.present()?;
        Ok(())
    }
}

pub fn run(args: &SplineArgs) -> anyhow::Result<()> {
    ensure!(
        args.radius_mm.is_finite() && args.radius_mm > 0.0,
        "--radius-mm must be > 0"
    );
    let comparison = SplineComparison::random(
        args.n as usize,
        args.depth_um * 1e-6,
        args.seed,
        args.samples as usize,
    )?;
    if let Some(csv) = &args.csv {
        write_atomically(csv, |tmp| {
            let mut file = std::io::BufWriter::new(std::fs::File::create(tmp)?);
            comparison.write_csv(&mut file)?;
            file.into_inner().map_err(|e| e.into_error())?.sync_all()?;
            Ok(())
        })?;
        println!("wrote {}", csv.display());
    }
    if let Some(out) = &args.out {
        let title = format!(
            "n = {} points on a {} mm circle, random depths (seed {})",
            args.n, args.radius_mm, args.seed
        );
        write_atomically(out, |tmp| comparison.draw_png(tmp, &title))?;
        println!("wrote {}", out.display());
    }
    println!(
        "max overshoot beyond the segment ranges: constrained {:.3} µm, periodic cubic {:.3} µm",
        comparison.overshoot(&comparison.constrained) * 1e6,
        comparison.overshoot(&comparison.cubic) * 1e6
    );
    Ok(())
}

/// Where a sans-serif TrueType font may be; `scripts/setup.sh` installs DejaVu.
const FONT_CANDIDATES: &[&str] = &[
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
];

/// Registers a font for plot text once per process. `TREPAN_FONT` overrides the search.
pub(crate) fn register_font() -> anyhow::Result<()> {
    static REGISTERED: std::sync::OnceLock<Result<(), String>> = std::sync::OnceLock::new();
    REGISTERED
        .get_or_init(|| {
            let candidates: Vec<PathBuf> = match std::env::var_os("TREPAN_FONT") {
                Some(path) => vec![path.into()],
                None => FONT_CANDIDATES.iter().map(PathBuf::from).collect(),
            };
            let (path, bytes) = candidates
                .iter()
                .find_map(|p| std::fs::read(p).ok().map(|b| (p, b)))
                .ok_or_else(|| {
                    format!(
                        "no TrueType font for plot text (tried {}); run scripts/setup.sh or set TREPAN_FONT",
                        candidates
                            .iter()
                            .map(|p| p.display().to_string())
                            .collect::<Vec<_>>()
                            .join(", ")
                    )
                })?;
            // plotters keeps fonts for the life of the process.
            let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
            plotters::style::register_font("sans-serif", FontStyle::Normal, bytes)
                .map_err(|_| format!("{} is not a TrueType font", path.display()))
        })
        .clone()
        .map_err(anyhow::Error::msg)
        .context("cannot draw the figure")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_has_the_documented_layout() {
        let c = SplineComparison::random(30, 300e-6, 7, 1000).unwrap();
        let mut out = Vec::new();
        c.write_csv(&mut out).unwrap();
        let text = String::from_utf8(out).unwrap();
        let mut lines = text.lines();
        assert_eq!(
            lines.next(),
            Some("kind,angle_rad,z_m,z_constrained_m,z_cubic_m")
        );
        let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
        assert!(rows.iter().all(|r| r.len() == 5));
        let knots: Vec<_> = rows.iter().filter(|r| r[0] == "knot").collect();
        let samples: Vec<_> = rows.iter().filter(|r| r[0] == "sample").collect();
        assert_eq!(knots.len(), 30);
        assert_eq!(samples.len(), 1000);
        assert!(
            knots
                .iter()
                .all(|r| !r[2].is_empty() && r[3].is_empty() && r[4].is_empty())
        );
        assert!(
            samples
                .iter()
                .all(|r| r[2].is_empty() && !r[3].is_empty() && !r[4].is_empty())
        );
        // Knot depths are within the drawn range.
        assert!(knots.iter().all(|r| {
            let z: f64 = r[2].parse().unwrap();
            (-300e-6..=0.0).contains(&z)
        }));
    }

    #[test]
    fn random_depths_are_reproducible_and_show_the_overshoot() {
        let a = SplineComparison::random(30, 300e-6, 11, 3600).unwrap();
        let b = SplineComparison::random(30, 300e-6, 11, 3600).unwrap();
        assert_eq!(a.knots, b.knots);
        assert_ne!(
            a.knots,
            SplineComparison::random(30, 300e-6, 12, 3600)
                .unwrap()
                .knots
        );
        assert!(a.overshoot(&a.constrained) <= 1e-15);
        assert!(a.overshoot(&a.cubic) > 1e-6, "{}", a.overshoot(&a.cubic));
    }
}
