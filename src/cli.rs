//! The command tree.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand};

/// Testbed for autonomous robotic drilling of a cranial window (simulated or real COBOTTA).
#[derive(Debug, Parser)]
#[command(name = "trepan", version, about)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Validate scenario files: exit 0 when all are valid, 2 when any is not.
    Check(CheckArgs),
    /// Print the pose of a link of the arm in its base frame, as JSON.
    Kinematics(KinematicsArgs),
    /// Run one trial and print its outcome: simulated, or on the real COBOTTA
    /// (`[backend] kind = "real"`; no motion without --arm).
    Trial(TrialArgs),
    /// Run many trials over random eggs in parallel: results.jsonl, summary.json, report.md.
    Batch(BatchArgs),
    /// Combine the results of batch shards (or of interrupted runs) into one summary.
    Merge(MergeArgs),
    /// Print a results table (results/tables.toml) as markdown, or --check / --update the
    /// tables that markdown files show.
    Table(TableArgs),
    /// Run an oracle trial and write camera frames with their labels every few seconds.
    Render(RenderArgs),
    /// Make a training set: frames of oracle trials over random eggs, with targets and boxes;
    /// or `dataset import` hand-annotated real frames into the same format.
    Dataset(DatasetCli),
    /// Train the completion network on a dataset (checkpoints every epoch; --resume goes on).
    Train(TrainArgs),
    /// Evaluate a trained network on a dataset: mAP at IoU 0.5, MAPE, frames per second.
    Eval(EvalArgs),
    /// Fit the network's per-point calibration on held-out oracle trials (calibration.json
    /// beside the weights), or --evaluate the shipped one on other trials.
    Calibrate(CalibrateArgs),
    /// Train the force model (completion from one pass's force window) on oracle trials and
    /// measure it on held-out ones.
    TrainForce(TrainForceArgs),
    /// Draw the paper's Fig. 4: constrained and periodic cubic splines through random depths.
    Spline(SplineArgs),
    /// The shell's height spread along the circle that the clamp's tilt and the operator's
    /// placement give: a plot against the tilt, and over a scenario's eggs.
    Placement(PlacementArgs),
    /// Draw a mouse skull of a scenario: its bone's thickness over the dorsal skull, the
    /// sutures, the sinus and the window's groove.
    SkullMap(SkullMapArgs),
    /// Serve a fake DENSO b-CAP controller (TCP and UDP) for dry runs of the real backend.
    FakeController(FakeControllerArgs),
    /// Serve a fake ATI Net F/T force/torque sensor (RDT over UDP) for dry runs.
    FakeForceSensor(FakeForceSensorArgs),
}

/// `trepan check`.
#[derive(Debug, Args)]
pub struct CheckArgs {
    /// Scenario files to validate.
    #[arg(required_unless_present = "print_default")]
    pub files: Vec<PathBuf>,
    /// Print the commented default scenario (the paper's experiment) and exit.
    #[arg(long, conflicts_with = "files")]
    pub print_default: bool,
    /// Print each scenario as it resolves: the files it extends merged, every default filled
    /// in and every path resolved.
    #[arg(long, conflicts_with = "print_default")]
    pub print_resolved: bool,
}

/// `trepan placement`.
#[derive(Debug, Args)]
pub struct PlacementArgs {
    /// The scenario file (its [egg] distributions, planner radius and [trials] seed).
    pub scenario: PathBuf,
    /// Eggs to draw, as trials 0.. of a batch would.
    #[arg(long, default_value_t = 1000)]
    pub trials: u64,
    /// Output figure (PNG).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Output data (CSV: kind,tilt_deg,offset_mm,apex_offset_mm,height_spread_mm).
    #[arg(long)]
    pub csv: Option<PathBuf>,
}

/// `trepan skull-map`.
#[derive(Debug, Args)]
pub struct SkullMapArgs {
    /// The scenario file (`[specimen] kind = "mouse_skull"`, its `[skull]` and planner radius).
    pub scenario: PathBuf,
    /// The trial seed whose skull to draw (as `trepan trial --seed`).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Output figure (PNG).
    #[arg(long)]
    pub out: PathBuf,
}

/// `trepan spline`.
#[derive(Debug, Args)]
pub struct SplineArgs {
    /// Number of points around the circle.
    #[arg(long, default_value_t = 30, value_parser = clap::value_parser!(u32).range(3..=100_000))]
    pub n: u32,
    /// Seed of the random depths.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Radius of the circle, millimetres.
    #[arg(long, default_value_t = 8.0, allow_negative_numbers = true)]
    pub radius_mm: f64,
    /// Depths are drawn uniformly from [-depth, 0], micrometres.
    #[arg(long, default_value_t = 300.0, allow_negative_numbers = true)]
    pub depth_um: f64,
    /// Samples of each spline around the circle (at least 1000).
    #[arg(long, default_value_t = 3600, value_parser = clap::value_parser!(u32).range(1000..=10_000_000))]
    pub samples: u32,
    /// Output figure (PNG).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Output data (CSV: kind,angle_rad,z_m,z_constrained_m,z_cubic_m).
    #[arg(long)]
    pub csv: Option<PathBuf>,
}

/// `trepan kinematics`.
#[derive(Debug, Args)]
pub struct KinematicsArgs {
    /// Joint angles in degrees, comma-separated, one per joint (q1,...,q6).
    #[arg(
        long,
        value_delimiter = ',',
        allow_negative_numbers = true,
        required = true
    )]
    pub q: Vec<f64>,
    /// The link whose pose to print.
    #[arg(long, default_value = "drill_tip")]
    pub link: String,
    /// URDF to load instead of the shipped CVR038 (assets/cvr038.urdf).
    #[arg(long)]
    pub urdf: Option<PathBuf>,
    /// The base link of the chain.
    #[arg(long, default_value = "base_link")]
    pub base: String,
}

/// Which completion estimator drives the planner.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum PerceptionChoice {
    /// The simulator's exact completion.
    Oracle,
    /// The trained completion network.
    Network,
}

impl PerceptionChoice {
    /// The estimator a run uses: the one chosen on the command line, else the scenario's.
    pub fn resolve(
        choice: Option<Self>,
        scenario: &trepan::scenario::Scenario,
    ) -> trepan_core::scenario::PerceptionKind {
        choice.map_or(scenario.perception.kind, Self::kind)
    }

    /// The estimator this choice names.
    pub fn kind(self) -> trepan_core::scenario::PerceptionKind {
        use trepan_core::scenario::PerceptionKind;
        match self {
            PerceptionChoice::Oracle => PerceptionKind::Oracle,
            PerceptionChoice::Network => PerceptionKind::Network,
        }
    }
}

/// `trepan trial`.
#[derive(Debug, Args)]
pub struct TrialArgs {
    /// The scenario file.
    pub scenario: PathBuf,
    /// The trial seed (the egg drawn and everything random in the trial).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Override the scenario's estimator.
    #[arg(long, value_enum)]
    pub perception: Option<PerceptionChoice>,
    /// The network's model directory, instead of the scenario's `[perception] model`.
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Print one JSON object instead of a summary.
    #[arg(long)]
    pub json: bool,
    /// Record the trial for rerun into this .rrd file (`rerun FILE.rrd` shows it).
    #[arg(long, conflicts_with = "spawn")]
    pub save: Option<PathBuf>,
    /// Record the trial into a rerun viewer started for it (needs `rerun` on PATH).
    #[arg(long)]
    pub spawn: bool,
    /// Real backend: allow motion (without it the run only connects, reads the joints and
    /// the camera, and sends no motion command).
    #[arg(long)]
    pub arm: bool,
    /// Real backend: the controller's address, confirming --arm without the prompt.
    #[arg(long, requires = "arm")]
    pub confirm_address: Option<std::net::IpAddr>,
}

/// `trepan fake-force-sensor`.
#[derive(Debug, Args)]
pub struct FakeForceSensorArgs {
    /// UDP port (the sensor's RDT port is 49152).
    #[arg(long, default_value_t = 49152)]
    pub port: u16,
    /// Address to listen on (loopback unless told otherwise).
    #[arg(long, default_value = "127.0.0.1")]
    pub bind: std::net::IpAddr,
    /// Records per second.
    #[arg(long, default_value_t = 1000.0)]
    pub rate_hz: f64,
    /// Counts per newton (the calibration the client must be configured with).
    #[arg(long, default_value_t = 1_000_000.0)]
    pub counts_per_n: f64,
    /// Counts per newton metre.
    #[arg(long, default_value_t = 1_000_000.0)]
    pub counts_per_n_m: f64,
    /// A constant load on the sensor: Fx,Fy,Fz in newtons.
    #[arg(long, value_delimiter = ',', num_args = 3, default_values_t = [0.0, 0.0, 0.0])]
    pub force_n: Vec<f64>,
    /// Leave out every k-th record (0: none).
    #[arg(long, default_value_t = 0)]
    pub drop_every: u32,
    /// Send every k-th record after the next (0: none).
    #[arg(long, default_value_t = 0)]
    pub swap_every: u32,
    /// Send every k-th record twice (0: none).
    #[arg(long, default_value_t = 0)]
    pub duplicate_every: u32,
    /// Report a fault in the status word from this record on.
    #[arg(long)]
    pub bad_status_from: Option<u32>,
    /// Send nothing after this record.
    #[arg(long)]
    pub silent_after: Option<u32>,
}

/// `trepan fake-controller`.
#[derive(Debug, Args)]
pub struct FakeControllerArgs {
    /// Port for both TCP and UDP.
    #[arg(long, default_value_t = 5007)]
    pub port: u16,
    /// Address to listen on (loopback unless told otherwise).
    #[arg(long, default_value = "127.0.0.1")]
    pub bind: std::net::IpAddr,
    /// Start the arm where this scenario's path starts (its [backend.real] circle), as an
    /// operator would have jogged it; without it the arm starts at HOME_POSE.
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// The servo's first-order time constant, ms (0: the joints reach each target at once).
    #[arg(long, default_value_t = 0.0)]
    pub servo_lag_ms: f64,
    /// Inject a fault: TARGET@N:FAULT[*COUNT], e.g. slvMove@100:drop, slvMove@50:delay=500,
    /// slvMove@10:error=0x80004005, slvMove@10:executing=50/20, slvMove@5:buf_full*3,
    /// slvMove@20:garbage, slvMove@20:disconnect. Repeatable.
    #[arg(long)]
    pub fault: Vec<trepan_hw::fake::FaultRule>,
}

/// `trepan batch`.
#[derive(Debug, Args)]
pub struct BatchArgs {
    /// The scenario file.
    pub scenario: PathBuf,
    /// Trials in the whole batch (all shards), instead of the scenario's `[trials] count`.
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    pub trials: Option<u64>,
    /// Trials run at once (default: one per CPU).
    #[arg(long, value_parser = clap::value_parser!(u16).range(1..))]
    pub jobs: Option<u16>,
    /// The batch directory (results.jsonl, summary.json, report.md).
    #[arg(long, default_value = "out/batch")]
    pub out: PathBuf,
    /// Go on with the batch in --out: finished trials are skipped.
    #[arg(long)]
    pub resume: bool,
    /// Run only part i of N (0 ≤ i < N): trial k when k mod N = i. `trepan merge` joins parts.
    #[arg(long)]
    pub shard: Option<trepan_core::batch::Shard>,
    /// Override the scenario's estimator.
    #[arg(long, value_enum)]
    pub perception: Option<PerceptionChoice>,
    /// The network's model directory, instead of the scenario's `[perception] model`.
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// The scenario seed, instead of its `[trials] seed` (experiments/seeds.toml gives each
    /// seed its one role).
    #[arg(long)]
    pub seed: Option<u64>,
}

/// `trepan table`.
#[derive(Debug, Args)]
pub struct TableArgs {
    /// The table to print.
    pub name: Option<String>,
    /// The tables file: each table's rows and their result directories.
    #[arg(long, default_value = "results/tables.toml")]
    pub tables: PathBuf,
    /// Print links to the result files relative to this directory.
    #[arg(long, default_value = ".")]
    pub links_from: PathBuf,
    /// Fail (exit 1) where a table in these markdown files differs from what its result files
    /// make.
    #[arg(long, num_args = 1.., value_name = "FILE")]
    pub check: Vec<PathBuf>,
    /// Write the tables in these markdown files anew.
    #[arg(long, num_args = 1.., value_name = "FILE", conflicts_with = "check")]
    pub update: Vec<PathBuf>,
}

/// `trepan calibrate`.
#[derive(Debug, Args)]
pub struct CalibrateArgs {
    /// The scenario (its eggs, camera and network).
    pub scenario: PathBuf,
    /// Trials to read.
    #[arg(long, default_value_t = 8, value_parser = clap::value_parser!(u64).range(1..))]
    pub trials: u64,
    /// First trial index: keep it off the training set's range and the test set's (the
    /// shipped calibration uses 50000; test sets use 100000).
    #[arg(long, default_value_t = 50_000)]
    pub first_trial: u64,
    /// The network's model directory, instead of the scenario's `[perception] model`; the
    /// calibration is written into it.
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Measure the model's calibration.json on these trials instead of fitting a new one.
    #[arg(long)]
    pub evaluate: bool,
    /// With --evaluate: store the calibrated readings' spread on these trials in
    /// calibration.json (`held_out`), the reading's uncertainty; the knots stay as they are.
    #[arg(long, requires = "evaluate")]
    pub write_spread: bool,
    /// Replace an existing calibration.json.
    #[arg(long)]
    pub force: bool,
    /// The scenario seed, instead of its `[trials] seed` (experiments/seeds.toml gives each
    /// seed its one role).
    #[arg(long)]
    pub seed: Option<u64>,
}

/// `trepan train-force`.
#[derive(Debug, Args)]
pub struct TrainForceArgs {
    /// The scenario (its eggs and a method that reads force).
    pub scenario: PathBuf,
    /// Where to write force.json, force.bpk and metrics.json.
    #[arg(long)]
    pub out: PathBuf,
    /// What drives the trials: the oracle, or the scenario's network (with its calibration
    /// and, if the scenario names one, its force model fused) as a batch runs them.
    #[arg(long, value_enum, default_value_t = PerceptionChoice::Oracle)]
    pub drive: PerceptionChoice,
    /// Training trials.
    #[arg(long, default_value_t = 24, value_parser = clap::value_parser!(u64).range(1..))]
    pub trials: u64,
    /// First training trial index (off the image network's and the calibration's ranges).
    #[arg(long, default_value_t = 200_000)]
    pub first_trial: u64,
    /// Held-out trials the metrics are measured on.
    #[arg(long, default_value_t = 8, value_parser = clap::value_parser!(u64).range(1..))]
    pub test_trials: u64,
    /// First held-out trial index.
    #[arg(long, default_value_t = 300_000)]
    pub first_test_trial: u64,
    /// Passes over the training windows.
    #[arg(long, default_value_t = 60, value_parser = clap::value_parser!(u32).range(1..))]
    pub epochs: u32,
    /// Seed of the weights and the shuffling.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// The scenario seed the training and test trials are drawn from, instead of its
    /// `[trials] seed` (the validate seed): the train seed of experiments/seeds.toml for a model
    /// to ship.
    #[arg(long)]
    pub trials_seed: Option<u64>,
    /// Trials run at once (default: one per CPU).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Replace a force model already in --out.
    #[arg(long)]
    pub force: bool,
}

/// `trepan merge`.
#[derive(Debug, Args)]
pub struct MergeArgs {
    /// Batch directories of one experiment (shards of it, or runs of different trial counts).
    #[arg(required = true)]
    pub dirs: Vec<PathBuf>,
    /// Where to write the merged results, summary and report.
    #[arg(long)]
    pub out: PathBuf,
    /// Replace results already in --out.
    #[arg(long)]
    pub force: bool,
}

/// `trepan render`.
#[derive(Debug, Args)]
pub struct RenderArgs {
    /// The scenario file.
    pub scenario: PathBuf,
    /// The trial seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Directory for the frames (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    /// Seconds of sim time between frames.
    #[arg(long, default_value_t = 10.0)]
    pub every: f64,
}

/// `trepan dataset`: a simulated set, or `trepan dataset import`.
#[derive(Debug, Args)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct DatasetCli {
    /// `import`, or nothing for a simulated set.
    #[command(subcommand)]
    pub command: Option<DatasetCommand>,
    /// The simulated set's arguments.
    #[command(flatten)]
    pub simulate: Option<DatasetArgs>,
}

/// `trepan dataset`'s subcommands.
#[derive(Debug, Subcommand)]
pub enum DatasetCommand {
    /// Turn hand-annotated frames (the paper's six-class masks as PNG, or COCO polygons as CVAT
    /// and Label Studio export them) into the training format, through the paper's annotation
    /// pipeline, for `trepan train --init-from` to fine-tune on.
    Import(ImportArgs),
}

/// `trepan dataset import`.
#[derive(Debug, Args)]
pub struct ImportArgs {
    /// Directory of the frames (PNG or JPEG).
    #[arg(long)]
    pub images: PathBuf,
    /// Directory of class masks, one per frame with the frame's file stem and `.png`: 8-bit
    /// grey, 0 background, 1 drill, 2–6 for 0, 25, 50, 75, 100 % drilled.
    #[arg(long, required_unless_present = "coco", conflicts_with = "coco")]
    pub masks: Option<PathBuf>,
    /// COCO JSON of polygons (`segmentation`), its images' `file_name` under --images, its
    /// categories named `drill`, `background` or a completion (`0%` … `100%`, `completion_50`).
    #[arg(long)]
    pub coco: Option<PathBuf>,
    /// Directory to write; must not exist yet or be empty.
    #[arg(long)]
    pub out: PathBuf,
    /// σ of the Gaussian that smooths the completion, in frame pixels (the paper gives none; 2
    /// px is about a third of the groove's width in the paper scenario's frame).
    #[arg(long, default_value_t = 2.0)]
    pub sigma_px: f64,
}

/// `trepan dataset` of simulated frames.
#[derive(Debug, Args)]
pub struct DatasetArgs {
    /// The scenario file (its [egg] distributions, [camera] and [trials] seed are used).
    pub scenario: PathBuf,
    /// Directory to write (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    /// Frames to write.
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=1_000_000))]
    pub frames: u32,
    /// Seconds of sim time between frames of one trial.
    #[arg(long, default_value_t = 8.0)]
    pub every: f64,
    /// First trial index (trial k uses the k-th seed derived from the scenario seed); use
    /// disjoint ranges for training and test sets.
    #[arg(long, default_value_t = 0)]
    pub first_trial: u64,
    /// Draw trial k's specimen, look and noise as `trepan batch` draws its trial k (by default
    /// a dataset's trials are other specimens than a batch's of the same seed and number).
    #[arg(long)]
    pub as_batch: bool,
    /// The scenario seed, instead of its `[trials] seed` (experiments/seeds.toml gives each
    /// seed its one role).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Run every n-th trial (the first included) on until every point reads at least 98 %
    /// done, instead of the scenario's stop rule, so that nearly finished grooves are among
    /// the frames; 0 runs none so.
    #[arg(long, default_value_t = 0)]
    pub full_completion_every: u64,
}

/// `trepan train`.
#[derive(Debug, Args)]
pub struct TrainArgs {
    /// Dataset written by `trepan dataset`.
    #[arg(long)]
    pub data: PathBuf,
    /// Output model directory (model.json, model.bpk, train.json, optimizer.bin, state.json).
    #[arg(long)]
    pub out: PathBuf,
    /// Go on from the last checkpoint in --out.
    #[arg(long)]
    pub resume: bool,
    /// Epochs in all.
    #[arg(long, default_value_t = 60)]
    pub epochs: usize,
    /// Frames per step.
    #[arg(long, default_value_t = 16)]
    pub batch_size: usize,
    /// Adam's learning rate at epoch 0 (it decays by 0.9995 per epoch).
    #[arg(long, default_value_t = 0.01)]
    pub learning_rate: f64,
    /// Weight of the relative completion error |p − g| / g over the pixels the MAPE counts
    /// (truth ≥ 5 %), added to the L2 term; 0 trains on the L2 alone.
    #[arg(long, default_value_t = 0.0)]
    pub relative_completion_weight: f32,
    /// ResNet depth: 18, 34 or 50.
    #[arg(long, default_value_t = 18)]
    pub depth: usize,
    /// Channels of the first ResNet stage (ResNet's own: 64).
    #[arg(long, default_value_t = 8)]
    pub width: usize,
    /// Side of the network input, pixels (a multiple of 64).
    #[arg(long, default_value_t = 192)]
    pub input_px: usize,
    /// Channels of the deconvolution stream.
    #[arg(long, default_value_t = 16)]
    pub decoder_channels: usize,
    /// Channels of the completion branch's refinement on the 128² crop (none without).
    #[arg(long)]
    pub refine_channels: Option<usize>,
    /// The refinement reads the camera frame under the box at this many samples per crop
    /// pixel and side (1–4), instead of the network's input image (needs --refine-channels).
    #[arg(long)]
    pub refine_detail: Option<usize>,
    /// Start from this trained model directory's weights instead of random ones; its network
    /// must be the one asked for, or it with less of a refinement (none, a narrower one, or
    /// one reading the input image).
    #[arg(long)]
    pub init_from: Option<PathBuf>,
    /// Seed of the weights, shuffling and augmentation.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Use only the first N frames.
    #[arg(long)]
    pub limit: Option<usize>,
    /// Train without augmentation.
    #[arg(long)]
    pub no_augment: bool,
    /// Where to train: `cpu` (burn flex) or `wgpu` (a GPU; needs the `gpu` feature).
    #[arg(long, value_enum, default_value_t = BackendChoice::Cpu)]
    pub backend: BackendChoice,
}

/// `trepan train --backend`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum BackendChoice {
    /// burn `flex` on the CPU.
    Cpu,
    /// burn's wgpu backend on the first GPU.
    Wgpu,
}

/// `trepan eval`.
#[derive(Debug, Args)]
pub struct EvalArgs {
    /// Model directory (model.json + model.bpk).
    #[arg(long)]
    pub model: PathBuf,
    /// Dataset written by `trepan dataset`.
    #[arg(long)]
    pub data: PathBuf,
    /// Use only the first N frames.
    #[arg(long)]
    pub limit: Option<usize>,
    /// This evaluation chooses the model (its epoch or its stage): record the dataset's trials
    /// as its selection data in the model's data.json.
    #[arg(long)]
    pub record_selection: bool,
    /// Print `{"map50":…, "mape_percent":…, "fps":…}` only.
    #[arg(long)]
    pub json: bool,
    /// Also write the boxes to this file in COCO's results format (image_id, category_id,
    /// bbox, score), for pycocotools against the dataset's annotations.json
    /// (scripts/coco-ap50.py).
    #[arg(long, value_name = "FILE")]
    pub detections: Option<PathBuf>,
}
