//! `trepan train`: trains the completion network on a dataset written by `trepan dataset`,
//! checkpointing every epoch (`--resume` goes on from the last one).

use anyhow::Context;
use trepan_net::data::Dataset;
use trepan_net::model::CompletionNetConfig;
use trepan_net::provenance::{DATA_FILE, ModelData, Role};
use trepan_net::train::{Backend, Progress, TrainConfig, train};

use crate::cli::BackendChoice;

use crate::cli::TrainArgs;
use crate::dataset::dataset_range;

/// Runs the command.
pub fn run(args: &TrainArgs) -> anyhow::Result<()> {
    let model = CompletionNetConfig::new()
        .with_depth(args.depth)
        .with_width(args.width)
        .with_input_px(args.input_px)
        .with_decoder_channels(args.decoder_channels)
        .with_refine_channels(args.refine_channels)
        .with_refine_detail(args.refine_detail);
    model.validate()?;
    let config = TrainConfig::new(model.clone())
        .with_epochs(args.epochs)
        .with_batch_size(args.batch_size)
        .with_learning_rate(args.learning_rate)
        .with_relative_completion_weight(args.relative_completion_weight)
        .with_seed(args.seed)
        .with_init_from(args.init_from.clone())
        .with_augment(!args.no_augment);
    let data = Dataset::load(
        &args.data,
        model.input_px,
        model.target_px,
        model.detail_px(),
        args.limit,
    )
    .with_context(|| format!("reading the dataset {}", args.data.display()))?;
    eprintln!(
        "training ResNet-{} width {} at {} px on {} frames from {} into {}",
        model.depth,
        model.width,
        model.input_px,
        data.examples.len(),
        args.data.display(),
        args.out.display()
    );
    let steps = data.examples.len().div_ceil(config.batch_size) as u64;
    let bar = crate::progress::bar(steps, "epoch {prefix} [{bar:30}] {pos}/{len} {msg} ({eta})");
    let mut last_epoch = usize::MAX;
    let mut report = |p: &Progress| {
        if p.epoch != last_epoch {
            last_epoch = p.epoch;
            bar.reset();
            bar.set_prefix(format!("{}/{}", p.epoch + 1, config.epochs));
        }
        bar.set_position(p.step as u64);
        bar.set_message(format!(
            "loss {:.4} (box {:.4}, drill {:.4}, completion {:.4})",
            p.loss.total(),
            p.loss.boxes,
            p.loss.drill,
            p.loss.completion
        ));
        if bar.is_hidden() && (p.step == p.steps || p.step.is_multiple_of(50)) {
            eprintln!(
                "epoch {} step {}/{}: loss {:.4} (box {:.4}, drill {:.4}, completion {:.4})",
                p.epoch + 1,
                p.step,
                p.steps,
                p.loss.total(),
                p.loss.boxes,
                p.loss.drill,
                p.loss.completion
            );
        }
    };
    let backend = match args.backend {
        BackendChoice::Cpu => Backend::Cpu,
        BackendChoice::Wgpu => Backend::Wgpu,
    };
    let state = train(&config, &data, &args.out, args.resume, backend, &mut report)?;
    bar.finish_and_clear();
    record_data(args)?;
    if let Some(last) = state.history.last() {
        eprintln!(
            "{} epochs done; last epoch's mean loss {:.4}; model in {}",
            state.epochs_done,
            last.loss.total(),
            args.out.display()
        );
    }
    Ok(())
}

/// Writes the model's data record (`data.json`): the trials of the dataset it was trained on,
/// after those of the model it was fine-tuned from and of its earlier epochs.
fn record_data(args: &TrainArgs) -> anyhow::Result<()> {
    let mut record = match args.resume {
        true => ModelData::read(&args.out)?.unwrap_or_default(),
        false => ModelData::default(),
    };
    if let Some(parent) = &args.init_from {
        match ModelData::read(parent)? {
            Some(data) => record.absorb(&data),
            None => eprintln!(
                "note: {} has no {DATA_FILE}: the data it was trained on is not recorded in this model's",
                parent.display()
            ),
        }
    }
    match dataset_range(&args.data)? {
        Some(range) => record.add(Role::Train, range),
        None => eprintln!(
            "note: {} does not say which trials it holds (written by an older trepan): not recorded",
            args.data.display()
        ),
    }
    record.write(&args.out)?;
    Ok(())
}
