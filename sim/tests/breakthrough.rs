//! The breakthrough detector (trepan_core::breakthrough) on the simulator's own force: the
//! voxel band, the arm's and the shell's compliance and the force sensor's errors. It must
//! fire when the burr goes through a shell, and neither on the sensor's noise alone nor while
//! the burr cuts along a groove.

use nalgebra::{UnitQuaternion, Vector3};
use trepan_core::breakthrough::{Breakthrough, BreakthroughDetector, BreakthroughParams};
use trepan_core::contact::{ContactParams, ThrustMonitor};
use trepan_core::force::Wrench;
use trepan_sim::band::{Band, BandParams, BurrContact, MembraneLaw};
use trepan_sim::compliance::{Compliance, ShellFlex};
use trepan_sim::egg::ColumnGeometry;
use trepan_sim::force_sensor::{ForceSensor, SensorSpec};
use trepan_sim::settings::{ForceSensorConfig, SimConfig};

const DT: f64 = 1.0 / 240.0;
const BURR: f64 = 0.25e-3;
const SHELL: f64 = 0.33e-3;
/// The scenarios' arm: 1 N/mm.
const ARM: f64 = 1000.0;
/// Handpiece weight on the sensor, N.
const WEIGHT: f64 = 0.12 * 9.81;

fn band(shell_m: f64) -> Band {
    let sim = SimConfig::default();
    Band::new(
        BandParams {
            voxel_m: 20e-6,
            inner_radius_m: 7.6e-3,
            outer_radius_m: 8.4e-3,
            removal_m2_per_n: sim.removal_mm3_per_n_m * 1e-9,
            suture_removal_m2_per_n: sim.removal_mm3_per_n_m * 1e-9,
            contact_stiffness_n_per_m3: sim.contact_stiffness_n_per_mm3 * 1e9,
            membrane: MembraneLaw::of(&sim),
        },
        |_, _| {
            Some(ColumnGeometry {
                outer_z: 0.0,
                membrane_top_z: -shell_m,
                membrane_bottom_z: -shell_m - 80e-6,
                suture: false,
                no_go: false,
            })
        },
    )
    .unwrap()
}

fn flex() -> ShellFlex {
    ShellFlex {
        modulus_pa: 39.9e9,
        poisson: 0.345,
        curvature_radius_m: 21.5e-3,
        burr_radius_m: BURR,
    }
}

/// The sensor, monitor and detector, fed the contact force (world frame, z up) step by step.
/// The drill points straight down, its sensor's z along the burr axis.
struct Chain {
    sensor: ForceSensor,
    monitor: ThrustMonitor,
    detector: BreakthroughDetector,
    found: Vec<Breakthrough>,
}

impl Chain {
    fn new(seed: u64) -> Self {
        let spec = SensorSpec::of(&ForceSensorConfig::default());
        Self {
            sensor: ForceSensor::new(spec, DT, 1, seed),
            monitor: ThrustMonitor::new(ContactParams::default()),
            detector: BreakthroughDetector::new(BreakthroughParams::default()),
            found: Vec::new(),
        }
    }

    fn step(&mut self, time_s: f64, force_n: Vector3<f64>) {
        // World (x, y, z) is sensor (x, −y, −z): the sensor's z points down the tool.
        let world = force_n + Vector3::new(0.0, 0.0, -WEIGHT);
        let in_sensor = Vector3::new(world.x, -world.y, -world.z);
        self.sensor
            .step(time_s, &Wrench::new(in_sensor, Vector3::zeros()), true);
        // The sensor's orientation in the world: half a turn about x.
        let tool = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
        for sample in self.sensor.take() {
            if let Some(reading) = self.monitor.push(&sample, &tool)
                && let Some(found) = self.detector.push(&reading)
            {
                self.found.push(found);
            }
        }
    }
}

/// Steps the burr commanded at `path(t)` (burr centre) for `seconds`, through the compliance;
/// returns the contacts.
fn drill(
    band: &mut Band,
    chain: &mut Chain,
    seconds: f64,
    path: impl Fn(f64) -> (Vector3<f64>, f64),
) -> Vec<(f64, BurrContact)> {
    let mut compliance = Compliance::new(ARM, flex());
    (0..(seconds / DT) as usize)
        .map(|k| {
            let t = k as f64 * DT;
            let (commanded, speed) = path(t);
            let burr = commanded + Vector3::z() * compliance.lag_m();
            let contact = band.apply_burr(burr, BURR, DT, speed);
            compliance.settle(&contact, SHELL);
            chain.step(t, contact.force_n);
            (t, contact)
        })
        .collect()
}

/// The spinning burr's surface speed at its lowest point for a 30 000 rpm, 55° lean.
fn surface_speed() -> f64 {
    30_000.0 / 60.0 * std::f64::consts::TAU * BURR * 55f64.to_radians().sin()
}

/// A breakthrough's force as the sensor sees it: the burr pressed with `peak` N, the press
/// released at `at` s with the arm's settling (the compliance settles a sudden change within
/// ≈ 46 ms on the nominal arm: a 15 ms time constant), leaving the membrane's 5 mN.
fn released(t: f64, at: f64, peak: f64) -> f64 {
    if t < 1.5 {
        0.0
    } else if t < at {
        peak * ((t - 1.5) / 1.0).min(1.0)
    } else {
        0.005 + (peak - 0.005) * (-(t - at) / 0.015).exp()
    }
}

#[test]
fn a_released_press_is_detected_through_the_sensor_once() {
    // 200 sensors (bias, drift, noise, vibration, filter, quantisation of their own), presses
    // of 40-120 mN released at 3 s.
    let mut delays = Vec::new();
    for seed in 0..200 {
        let peak = 0.04 + 0.08 * (seed % 5) as f64 / 4.0;
        let mut chain = Chain::new(seed);
        for k in 0..(5.0 / DT) as usize {
            let t = k as f64 * DT;
            chain.step(
                t,
                Vector3::new(0.3 * released(t, 3.0, peak), 0.0, released(t, 3.0, peak)),
            );
        }
        assert_eq!(chain.found.len(), 1, "seed {seed}: {:?}", chain.found);
        delays.push(chain.found[0].time_s - 3.0);
    }
    let worst = delays.iter().cloned().fold(0.0, f64::max);
    let first = delays.iter().cloned().fold(f64::INFINITY, f64::min);
    eprintln!("breakthrough detected {first:.3}-{worst:.3} s after the release");
    // The filter (35 Hz), the 1/30 s window and the release itself: 20-100 ms.
    assert!(first > 0.0 && worst < 0.1, "delays {first:.3}-{worst:.3} s");
}

#[test]
fn noise_alone_never_reads_as_a_breakthrough() {
    // 1000 windows of 1 s (after a 1 s tare) with the burr in the air, each its own sensor.
    let mut alarms = 0;
    for seed in 0..1000 {
        let mut chain = Chain::new(seed);
        for k in 0..(2.0 / DT) as usize {
            chain.step(k as f64 * DT, Vector3::zeros());
        }
        alarms += chain.found.len();
    }
    assert_eq!(alarms, 0);
}

#[test]
fn cutting_along_a_groove_never_reads_as_a_breakthrough() {
    // The burr goes round the circle at 2 mm/s, sinking 2 µm/s into a shell too thick to
    // go through: 10 laps, 250 s of cutting with the force changing as the groove deepens.
    let mut band = band(1.0e-3);
    let mut chain = Chain::new(7);
    let (radius, speed) = (8.0e-3, 2e-3);
    let contacts = drill(&mut band, &mut chain, 251.0, |t| {
        let moving = (t - 1.0).max(0.0);
        let angle = speed * moving / radius;
        let bottom = 20e-6 - 2e-6 * moving;
        (
            Vector3::new(radius * angle.cos(), radius * angle.sin(), bottom + BURR),
            surface_speed(),
        )
    });
    let mean_force =
        contacts.iter().map(|(_, c)| c.force_n.norm()).sum::<f64>() / contacts.len() as f64;
    assert!(
        mean_force > 0.02,
        "the burr cuts: mean force {mean_force} N"
    );
    assert!(chain.found.is_empty(), "{:?}", chain.found);
}
