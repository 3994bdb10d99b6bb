//! Training (paper §IV-B.3): Adam at lr0·decay^epoch, batches of 16, augmentation, the loss of
//! [`crate::loss`]; a checkpoint after every epoch so an interrupted run resumes where it was.
//!
//! An output directory holds `model.json` and `model.bpk` (a model directory, [`crate::store`]),
//! `train.json` (this [`TrainConfig`]), `optimizer.bin` (Adam's moments) and `state.json`
//! (epochs done and the loss history).

use std::path::{Path, PathBuf};
use std::time::Instant;

use burn::config::Config;
use burn::module::Module;
use burn::optim::{AdamConfig, GradientsParams};
use burn::tensor::{Bytes, Device, Tensor};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::boxes::NormBox;
use crate::data::{Augment, Batch, Dataset};
use crate::loss::{
    MultiboxParams, boundary_loss, dice_loss, dice_weight, l2_loss, multibox_loss,
    relative_error_loss,
};
use crate::model::{CompletionNet, CompletionNetConfig, NetOutput};
use crate::store::{self, CONFIG_FILE, ModelError, WEIGHTS_FILE, write_json, write_whole};
use trepan_core::perception::MAPE_FLOOR;

/// How to train. Saved beside the weights as `train.json`.
#[derive(Config, Debug, PartialEq)]
pub struct TrainConfig {
    /// The network.
    pub model: CompletionNetConfig,
    /// Epochs to run in all.
    #[config(default = 60)]
    pub epochs: usize,
    /// Frames per step.
    #[config(default = 16)]
    pub batch_size: usize,
    /// Adam's learning rate at epoch 0 (paper: 0.01).
    #[config(default = 0.01)]
    pub learning_rate: f64,
    /// Factor per epoch (paper: 0.9995).
    #[config(default = 0.9995)]
    pub learning_rate_decay: f64,
    /// Weight of L_com (the per-pixel mean squared error is small next to L_bb).
    #[config(default = 100.0)]
    pub completion_weight: f32,
    /// Weight of the relative completion error over the pixels the MAPE counts (0: the
    /// paper's L2 alone).
    #[config(default = 0.0)]
    pub relative_completion_weight: f32,
    /// Augment the frames.
    #[config(default = true)]
    pub augment: bool,
    /// Seed of the initial weights, the shuffling and the augmentation.
    #[config(default = 0)]
    pub seed: u64,
    /// A trained model directory to start from instead of random weights. Its network must be
    /// this one, or this one with less of a refinement: none (it then starts as a
    /// pass-through), a narrower one (its new channels start with no effect), or one reading
    /// the input image (its image weights are then shared out over the frame's sub-pixels).
    pub init_from: Option<PathBuf>,
}

/// Where training runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Backend {
    /// burn `flex` on the CPU (always built).
    #[default]
    Cpu,
    /// burn's wgpu backend on the first GPU (feature `wgpu`).
    Wgpu,
}

impl Backend {
    /// The autodiff device, or why this build cannot give it.
    pub fn training_device(self) -> Result<Device, TrainError> {
        match self {
            Backend::Cpu => Ok(Device::flex().autodiff()),
            #[cfg(feature = "wgpu")]
            Backend::Wgpu => Ok(Device::wgpu(burn::tensor::DeviceKind::DiscreteGpu(0)).autodiff()),
            #[cfg(not(feature = "wgpu"))]
            Backend::Wgpu => Err(TrainError::Config(
                "this build has no GPU backend; build with `--features gpu`".into(),
            )),
        }
    }
}

/// Why training stopped.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum TrainError {
    /// A file of the output directory.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// The configuration is unusable.
    #[error("{0}")]
    Config(String),
    /// The directory holds another run.
    #[error("{path}: {why}")]
    Resume {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        why: String,
    },
    /// The loss stopped being a number.
    #[error("the loss became {loss} at epoch {epoch}, step {step}; lower the learning rate")]
    Diverged {
        /// Epoch.
        epoch: usize,
        /// Step in the epoch.
        step: usize,
        /// The value.
        loss: f32,
    },
}

/// The loss of one step, by term.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct LossParts {
    /// L_bb.
    pub boxes: f32,
    /// L_drill.
    pub drill: f32,
    /// L_com (weighted).
    pub completion: f32,
}

impl LossParts {
    /// Their sum.
    pub fn total(&self) -> f32 {
        self.boxes + self.drill + self.completion
    }
}

/// One epoch in the history.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EpochRecord {
    /// Epoch index.
    pub epoch: usize,
    /// Mean loss over its steps.
    pub loss: LossParts,
    /// Learning rate.
    pub learning_rate: f64,
    /// Wall time, seconds.
    pub seconds: f64,
}

/// `state.json`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TrainState {
    /// Epochs finished.
    pub epochs_done: usize,
    /// One record per finished epoch.
    pub history: Vec<EpochRecord>,
}

/// What the progress callback sees after each step.
#[derive(Debug, Clone, Copy)]
pub struct Progress {
    /// Epoch.
    pub epoch: usize,
    /// Steps done in this epoch.
    pub step: usize,
    /// Steps per epoch.
    pub steps: usize,
    /// This step's loss.
    pub loss: LossParts,
}

/// The whole loss for a batch: `(L, parts)`.
pub fn batch_loss(
    net: &CompletionNet,
    out: NetOutput,
    batch: &Batch,
    priors: &[NormBox],
    epoch: usize,
    config: &TrainConfig,
) -> (Tensor<1>, LossParts) {
    let l_bb = multibox_loss(
        out.loc,
        out.conf,
        &batch.boxes,
        priors,
        MultiboxParams::default(),
    );
    // The completion branch is cropped by the true box during training (frames without one
    // are cropped by the whole image and weighted 0).
    let boxes: Vec<NormBox> = batch
        .boxes
        .iter()
        .map(|b| b.unwrap_or(NormBox::WHOLE))
        .collect();
    let t = config.model.target_px;
    let crops = net.crops(out.branch, &boxes, t, batch.detail.clone());
    let [b, _, _, _] = crops.dims();
    let drill = crops.clone().narrow(1, 0, 1).reshape([b, t, t]);
    let completion = crops.narrow(1, 1, 1).reshape([b, t, t]);
    let alpha = dice_weight(epoch);
    let with_box = batch.has_box.clone();
    let frames = batch.boxes.iter().filter(|b| b.is_some()).count().max(1) as f32;
    let l_drill = ((dice_loss(drill.clone(), batch.drill.clone()) * alpha
        + boundary_loss(drill, batch.drill_distance.clone()) * (1.0 - alpha))
        * with_box.clone())
    .sum()
        / frames;
    let mut per_frame =
        l2_loss(completion.clone(), batch.completion.clone()) * config.completion_weight;
    if config.relative_completion_weight > 0.0 {
        per_frame = per_frame
            + relative_error_loss(completion, batch.completion.clone(), MAPE_FLOOR)
                * config.relative_completion_weight;
    }
    let l_com = (per_frame * with_box).sum() / frames;
    let value = |t: &Tensor<1>| t.clone().into_data().try_to_vec::<f32>().expect("f32")[0];
    let parts = LossParts {
        boxes: value(&l_bb),
        drill: value(&l_drill),
        completion: value(&l_com),
    };
    (l_bb + l_drill + l_com, parts)
}

fn read_state(path: &Path) -> Result<TrainState, TrainError> {
    let text = std::fs::read_to_string(path).map_err(|source| ModelError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    serde_json::from_str(&text).map_err(|e| TrainError::Resume {
        path: path.to_path_buf(),
        why: format!("not a training state: {e}"),
    })
}

/// Trains on `data` into `out` on `backend`, resuming from its last checkpoint when `resume`
/// is set; calls `progress` after every step. Returns the final state.
pub fn train(
    config: &TrainConfig,
    data: &Dataset,
    out: &Path,
    resume: bool,
    backend: Backend,
    progress: &mut dyn FnMut(&Progress),
) -> Result<TrainState, TrainError> {
    config
        .model
        .validate()
        .map_err(|e| TrainError::Config(e.to_string()))?;
    if config.batch_size == 0 {
        return Err(TrainError::Config("batch_size must be at least 1".into()));
    }
    for (name, weight) in [
        ("completion_weight", config.completion_weight),
        (
            "relative_completion_weight",
            config.relative_completion_weight,
        ),
    ] {
        if !(weight.is_finite() && weight >= 0.0) {
            return Err(TrainError::Config(format!(
                "{name} must be a finite number ≥ 0, not {weight}"
            )));
        }
    }
    if data.input_px != config.model.input_px || data.target_px != config.model.target_px {
        return Err(TrainError::Config(format!(
            "the dataset was loaded at {} px / {} px targets, the model wants {} / {}",
            data.input_px, data.target_px, config.model.input_px, config.model.target_px
        )));
    }
    if let Some(side) = config.model.detail_px()
        && data
            .examples
            .iter()
            .any(|e| e.detail.len() != side * side * 3)
    {
        return Err(TrainError::Config(format!(
            "the model's refinement reads the frame at {side} px, and the dataset was loaded \
             without those crops"
        )));
    }
    let device = backend.training_device()?;
    device.seed(config.seed);
    let state_path = out.join("state.json");
    let train_path = out.join("train.json");
    let optimizer_path = out.join("optimizer.bin");
    let mut net = config
        .model
        .init(&device)
        .map_err(|e| TrainError::Config(e.to_string()))?;
    let mut optimizer = AdamConfig::new().init();
    let mut state = TrainState::default();
    if state_path.exists() {
        if !resume {
            return Err(TrainError::Resume {
                path: state_path,
                why: "this directory holds a training run; resume it or choose another".into(),
            });
        }
        // Only what makes it the same run is compared, so runs saved before a training knob
        // was added still resume.
        #[derive(Deserialize)]
        struct SavedRun {
            model: CompletionNetConfig,
            seed: u64,
        }
        let saved: SavedRun =
            serde_json::from_str(&std::fs::read_to_string(&train_path).map_err(|source| {
                ModelError::Io {
                    path: train_path.clone(),
                    source,
                }
            })?)
            .map_err(|e| TrainError::Resume {
                path: train_path.clone(),
                why: e.to_string(),
            })?;
        if saved.model != config.model || saved.seed != config.seed {
            return Err(TrainError::Resume {
                path: train_path,
                why: "the run in this directory has another model or seed".into(),
            });
        }
        state = read_state(&state_path)?;
        net = store::load_weights(net, &out.join(WEIGHTS_FILE))?;
        let bytes = std::fs::read(&optimizer_path).map_err(|source| ModelError::Io {
            path: optimizer_path.clone(),
            source,
        })?;
        optimizer = optimizer
            .from_bytes(Bytes::from_bytes_vec(bytes))
            .map_err(|e| TrainError::Resume {
                path: optimizer_path.clone(),
                why: e.to_string(),
            })?;
    }
    if state.epochs_done == 0
        && let Some(base) = &config.init_from
    {
        net = start_from(base, &config.model, &device)?;
    }
    write_json(&out.join(CONFIG_FILE), &config.model)?;
    write_json(&train_path, config)?;

    let priors = config.model.default_boxes();
    let steps = data.examples.len().div_ceil(config.batch_size);
    for epoch in state.epochs_done..config.epochs {
        let started = Instant::now();
        let lr = config.learning_rate * config.learning_rate_decay.powi(epoch as i32);
        let mut rng =
            ChaCha8Rng::seed_from_u64(config.seed ^ (epoch as u64).wrapping_mul(0x9e37_79b9));
        let mut order: Vec<usize> = (0..data.examples.len()).collect();
        order.shuffle(&mut rng);
        let mut sum = LossParts::default();
        for (step, chunk) in order.chunks(config.batch_size).enumerate() {
            let examples: Vec<_> = chunk
                .iter()
                .map(|&k| {
                    let e = &data.examples[k];
                    if config.augment {
                        Augment::draw(&mut rng, e.bbox.as_ref()).apply(
                            e,
                            data.input_px,
                            data.target_px,
                        )
                    } else {
                        e.clone()
                    }
                })
                .collect();
            let batch = Batch::new(
                &examples,
                data.input_px,
                data.target_px,
                config.model.refine_detail,
                &device,
            );
            let output = net.forward(batch.images.clone());
            let (loss, parts) = batch_loss(&net, output, &batch, &priors, epoch, config);
            if !parts.total().is_finite() {
                return Err(TrainError::Diverged {
                    epoch,
                    step,
                    loss: parts.total(),
                });
            }
            let grads = GradientsParams::from_grads(loss.backward(), &net);
            net = optimizer.step(lr, net, grads);
            sum.boxes += parts.boxes;
            sum.drill += parts.drill;
            sum.completion += parts.completion;
            progress(&Progress {
                epoch,
                step: step + 1,
                steps,
                loss: parts,
            });
        }
        let n = steps as f32;
        state.history.push(EpochRecord {
            epoch,
            loss: LossParts {
                boxes: sum.boxes / n,
                drill: sum.drill / n,
                completion: sum.completion / n,
            },
            learning_rate: lr,
            seconds: started.elapsed().as_secs_f64(),
        });
        state.epochs_done = epoch + 1;
        checkpoint(&net, &optimizer, &state, out)?;
    }
    Ok(state)
}

/// The trained network in `dir` as the start of a run of `model` (see
/// [`TrainConfig::init_from`]).
fn start_from(
    dir: &Path,
    model: &CompletionNetConfig,
    device: &Device,
) -> Result<CompletionNet, TrainError> {
    let (base, net) = store::open(dir, device)?;
    let trunk = |c: &CompletionNetConfig| CompletionNetConfig {
        refine_channels: None,
        refine_detail: None,
        ..c.clone()
    };
    // The refinement may be added, moved onto the frame and widened, never taken away.
    let refinement_grows = match (base.refine_channels, model.refine_channels) {
        (None, _) => true,
        (Some(b), Some(m)) => {
            b <= m && (base.refine_detail.is_none() || base.refine_detail == model.refine_detail)
        }
        (Some(_), None) => false,
    };
    if trunk(&base) != trunk(model) || !refinement_grows {
        return Err(TrainError::Config(format!(
            "{}: the model to start from is {base:?}, which is not {model:?} with less of a \
             refinement (none, a narrower one, or one reading the input image)",
            dir.join(CONFIG_FILE).display()
        )));
    }
    Ok(net.with_refinement(model, device))
}

fn checkpoint(
    net: &CompletionNet,
    optimizer: &burn::optim::ModuleOptimizer,
    state: &TrainState,
    out: &Path,
) -> Result<(), TrainError> {
    // Weights are saved from the inference copy so the file loads on any device.
    store::save_weights(&net.valid(), &out.join(WEIGHTS_FILE))?;
    let path = out.join("optimizer.bin");
    let bytes = optimizer.into_bytes().map_err(|e| TrainError::Resume {
        path: path.clone(),
        why: e.to_string(),
    })?;
    write_whole(&path, &bytes)?;
    write_json(&out.join("state.json"), state)?;
    Ok(())
}
