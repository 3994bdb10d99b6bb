//! Where the burr really is: the commanded burr centre, pushed back up by the contact force
//! through the arm's and the shell's compliance in series.
//!
//! The arm is position-controlled, so a feed faster than the burr can cut does not stop the
//! command: it raises the force until the cut keeps pace, and the command runs ahead of the cut
//! by force ÷ stiffness. The shell's share of the compliance is that of a shallow spherical
//! shell under a point load (Reissner) in series with the ligament left under the groove, a
//! strip clamped at both sides of the groove, whose stiffness falls with the cube of its
//! thickness: near breakthrough the thin shell flexes away under the burr, and when it goes the
//! stored deflection is released at once. Only the vertical is compliant (the thrust is mostly
//! vertical; the groove's walls are stiff).

use crate::band::BurrContact;

/// The shell's stiffness under the burr.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShellFlex {
    /// Young's modulus, Pa.
    pub modulus_pa: f64,
    /// Poisson's ratio.
    pub poisson: f64,
    /// Radius of curvature of the shell around the circle, metres.
    pub curvature_radius_m: f64,
    /// The burr's radius, metres (the ligament under it spans one diameter).
    pub burr_radius_m: f64,
}

impl ShellFlex {
    /// Reissner's point-load stiffness of a shallow spherical shell of thickness `t`:
    /// 4·E·t² / (R·√(3(1 − ν²))).
    pub fn global_n_per_m(&self, thickness_m: f64) -> f64 {
        4.0 * self.modulus_pa * thickness_m.powi(2)
            / (self.curvature_radius_m * (3.0 * (1.0 - self.poisson.powi(2))).sqrt())
    }

    /// The ligament left under the groove, a strip one burr diameter wide clamped across one
    /// burr diameter, loaded at its middle: 16·E·t³ / (2r)².
    pub fn ligament_n_per_m(&self, thickness_m: f64) -> f64 {
        16.0 * self.modulus_pa * thickness_m.powi(3) / (2.0 * self.burr_radius_m).powi(2)
    }

    /// The shell under the burr, `full_m` thick around the groove with `below_m` left under
    /// the burr: the two in series.
    pub fn n_per_m(&self, full_m: f64, below_m: f64) -> f64 {
        series(self.global_n_per_m(full_m), self.ligament_n_per_m(below_m))
    }
}

/// Two springs in series.
fn series(a: f64, b: f64) -> f64 {
    if a <= 0.0 || b <= 0.0 {
        0.0
    } else {
        a * b / (a + b)
    }
}

/// The burr's vertical offset from its command, settled against the contact step by step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Compliance {
    /// Stiffness of the arm and handpiece at the burr, N/m.
    pub arm_n_per_m: f64,
    /// The shell's.
    pub shell: ShellFlex,
    lag_m: f64,
    shell_deflection_m: f64,
}

impl Compliance {
    /// A burr where it was commanded.
    pub fn new(arm_n_per_m: f64, shell: ShellFlex) -> Self {
        Self {
            arm_n_per_m,
            shell,
            lag_m: 0.0,
            shell_deflection_m: 0.0,
        }
    }

    /// How far above its command the burr is, metres.
    pub fn lag_m(&self) -> f64 {
        self.lag_m
    }

    /// How far the shell under the burr is bent down, metres (part of the lag).
    pub fn shell_deflection_m(&self) -> f64 {
        self.shell_deflection_m
    }

    /// The stiffness between the command and the material: the arm, and the shell when the
    /// burr presses on shell (`full_shell_m` thick around the groove).
    pub fn stiffness_n_per_m(&self, contact: &BurrContact, full_shell_m: f64) -> f64 {
        if !contact.touches_shell {
            return self.arm_n_per_m;
        }
        let shell = if contact.shell_below_m > 0.0 {
            self.shell.n_per_m(full_shell_m, contact.shell_below_m)
        } else {
            // On the groove's walls, the full shell around it carries the load.
            self.shell.global_n_per_m(full_shell_m)
        };
        series(self.arm_n_per_m, shell)
    }

    /// Moves the burr toward balance with the contact measured at the present lag: one Newton
    /// step on k·s = F_z(s), with the contact's slope bounded from above (the band's
    /// `stiffness_n_per_m`, the penalty over the burr's whole projected area). The voxel
    /// contact's force is a staircase in the burr's position (a layer of voxel centres enters
    /// or leaves at once), so its local slope swings between zero and more than that bound; a
    /// step with the bound never overshoots, averages the stairs without bias, and settles a
    /// sudden change (breakthrough) within 1 + bound/k substeps (≈ 11, 46 ms, for the nominal
    /// contact on a 1 N/mm arm).
    pub fn settle(&mut self, contact: &BurrContact, full_shell_m: f64) {
        let k = self.stiffness_n_per_m(contact, full_shell_m);
        let force = contact.force_n.z.max(0.0);
        let residual = force - k * self.lag_m;
        self.lag_m = (self.lag_m + residual / (contact.stiffness_n_per_m + k)).max(0.0);
        self.shell_deflection_m = if contact.touches_shell && k < self.arm_n_per_m {
            let shell = 1.0 / (1.0 / k - 1.0 / self.arm_n_per_m);
            force / shell
        } else {
            0.0
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::band::{Band, BandParams, MembraneLaw};
    use crate::egg::ColumnGeometry;
    use nalgebra::Vector3;

    fn flex() -> ShellFlex {
        ShellFlex {
            modulus_pa: 39.9e9,
            poisson: 0.345,
            curvature_radius_m: 21.5e-3,
            burr_radius_m: 0.25e-3,
        }
    }

    #[test]
    fn reissner_and_the_ligament_give_their_closed_forms() {
        let f = flex();
        // 4·39.9e9·(0.33e-3)² / (21.5e-3·√(3·(1 − 0.345²))) = 4.97e5 N/m.
        let global = f.global_n_per_m(0.33e-3);
        assert!((global - 4.973e5).abs() / 4.973e5 < 0.001, "{global}");
        // Halving the ligament's thickness makes it 8× softer.
        let ratio = f.ligament_n_per_m(40e-6) / f.ligament_n_per_m(20e-6);
        assert!((ratio - 8.0).abs() < 1e-9);
        // In series, the softer spring dominates.
        let thin = f.n_per_m(0.33e-3, 20e-6);
        assert!(thin < f.ligament_n_per_m(20e-6) && thin > 0.9 * f.ligament_n_per_m(20e-6));
    }

    #[test]
    fn settles_where_spring_and_contact_balance() {
        // A linear contact: F = k_c·(d − s) with d = 50 µm of commanded interference.
        let mut c = Compliance::new(1000.0, flex());
        let (k_c, d) = (3000.0, 50e-6);
        for _ in 0..200 {
            let contact = BurrContact {
                force_n: nalgebra::Vector3::new(0.0, 0.0, (k_c * (d - c.lag_m())).max(0.0)),
                stiffness_n_per_m: k_c,
                ..BurrContact::default()
            };
            c.settle(&contact, 0.33e-3);
        }
        // Balance: 1000·s = 3000·(d − s), s = 0.75 d.
        assert!((c.lag_m() - 0.75 * d).abs() < 1e-9, "{}", c.lag_m());
        assert_eq!(c.shell_deflection_m(), 0.0, "no shell touched");
    }

    /// Plunges the burr into a 1.2 mm slab at `feed` for `seconds` on an arm of `arm` N/m:
    /// (mean force and mean lag over the last second, commanded bottom depth, cut depth under
    /// the burr, at the end), SI. (The lag jitters by a voxel's worth as layers go.)
    fn plunge(feed: f64, seconds: f64, arm: f64) -> (f64, f64, f64, f64) {
        let (r, k_w, k_c, v) = (0.25e-3, 1.5e-9, 5e10, 0.64);
        let mut band = Band::new(
            BandParams {
                voxel_m: 20e-6,
                inner_radius_m: 7e-3,
                outer_radius_m: 9e-3,
                removal_m2_per_n: k_w,
                suture_removal_m2_per_n: k_w,
                contact_stiffness_n_per_m3: k_c,
                membrane: MembraneLaw::of(&crate::settings::SimConfig::default()),
            },
            |_, _| {
                Some(ColumnGeometry {
                    outer_z: 0.0,
                    membrane_top_z: -1.2e-3,
                    membrane_bottom_z: -1.26e-3,
                    suture: false,
                    no_go: false,
                })
            },
        )
        .unwrap();
        let mut compliance = Compliance::new(arm, flex());
        let dt = 1.0 / 240.0;
        let steps = (seconds / dt) as usize;
        let (x, y) = (8.01e-3, 0.01e-3);
        let (mut forces, mut lags) = (Vec::new(), Vec::new());
        let mut bottom = 0.0;
        for k in 0..steps {
            bottom = -feed * k as f64 * dt;
            let commanded = Vector3::new(x, y, bottom + r);
            let contact = band.apply_burr(commanded + Vector3::z() * compliance.lag_m(), r, dt, v);
            compliance.settle(&contact, 1.2e-3);
            if k + 240 >= steps {
                forces.push(contact.force_n.z);
                lags.push(compliance.lag_m());
            }
        }
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
        let cut = band.completion_at(x, y).unwrap() * 1.2e-3;
        (mean(&forces), mean(&lags), -bottom, cut)
    }

    #[test]
    fn feeding_faster_than_the_cut_raises_the_force_and_leaves_the_command_ahead() {
        let arm = 200.0;
        let (f1, lag1, commanded1, cut1) = plunge(50e-6, 8.0, arm);
        let (f2, lag2, commanded2, cut2) = plunge(100e-6, 8.0, arm);
        // Archard in steady state, locally: the vertical feed f advances the surface at
        // f·cos θ where its normal leans θ from the vertical, so the pressure there is
        // f·cos θ/(k_w·v), and over the hemisphere the vertical resultant is
        // ∫ p·cos θ dA = (2/3)·πr²·f/(k_w·v). The force doubles with the feed ...
        let analytic = |feed: f64| {
            2.0 / 3.0 * feed * std::f64::consts::PI * 0.25e-3f64.powi(2) / (1.5e-9 * 0.64)
        };
        for (force, feed) in [(f1, 50e-6), (f2, 100e-6)] {
            let expected = analytic(feed);
            assert!(
                (force - expected).abs() / expected < 0.15,
                "feed {feed:e} m/s: force {force:e} N, Archard {expected:e} N"
            );
        }
        assert!(f2 / f1 > 1.7 && f2 / f1 < 2.3, "{f1} → {f2}");
        // ... and the command runs ahead of the cut by force / stiffness (the shell, 1.2 mm
        // thick, is much stiffer than the arm).
        for (force, lag, commanded, cut) in
            [(f1, lag1, commanded1, cut1), (f2, lag2, commanded2, cut2)]
        {
            assert!(
                (lag - force / arm).abs() / lag < 0.1,
                "lag {lag:e} vs F/k {:e}",
                force / arm
            );
            assert!(lag > 30e-6, "{lag:e}");
            // The cut under the burr's axis is the commanded depth less the lag, to a voxel.
            assert!(
                ((commanded - lag) - cut).abs() <= 21e-6,
                "commanded {commanded:e}, lag {lag:e}, cut {cut:e}"
            );
        }
    }

    #[test]
    fn the_thinning_ligament_lets_the_shell_flex_more() {
        let c = Compliance::new(1000.0, flex());
        let contact = |below: f64| BurrContact {
            touches_shell: true,
            shell_below_m: below,
            ..BurrContact::default()
        };
        let deflection_per_newton = |below: f64| {
            let mut c = c;
            let mut contact = contact(below);
            contact.force_n = Vector3::new(0.0, 0.0, 0.1);
            contact.stiffness_n_per_m = 1e9;
            c.settle(&contact, 0.33e-3);
            c.shell_deflection_m() / 0.1
        };
        let (thick, thin) = (deflection_per_newton(100e-6), deflection_per_newton(20e-6));
        // 100 µm left: 2.4e-6 m/N; 20 µm: 5.1e-5 m/N.
        assert!(thin > 15.0 * thick, "{thick:e} → {thin:e} m/N");
        // With 20 µm left the ligament (2.0e4 N/m) is still stiffer than the arm (1e3 N/m),
        // which carries most of the lag.
        assert!(c.stiffness_n_per_m(&contact(20e-6), 0.33e-3) > 900.0);
    }
}
