//! `pwf eval --data DIR_OR_MCAP... --out REPORT_DIR`: the paper's evaluation
//! end to end, from recordings to Table 1, Table 2 and Figure 7.
//!
//! Stages, each timed in `results.json`:
//! 1. **load**: every trial's labels, features and overhead image
//!    ([`dataset`]);
//! 2. **trunk**: the pretrained trunk's features of every image, computed
//!    once (the frozen-trunk mode trains on them; see [`pwf_embed`]);
//! 3. **embeddings**: one embedding head per triplet metric ([`spaces`]),
//!    trained on the training split of its table;
//! 4. **classifiers**: 3-layer MLPs on the embeddings and on the baselines'
//!    inputs, scored as [`protocol`] says;
//! 5. **report**: the tables with the paper's values beside this run's
//!    ([`paper`]), the paper's findings checked on them ([`findings`]),
//!    `results.json` and the figures ([`report`], [`figures`]);
//! 6. **live models**: what the live analyzer embeds and predicts with
//!    ([`live`]), in `REPORT_DIR/models`.

mod dataset;
mod figures;
mod findings;
mod live;
mod paper;
mod protocol;
mod report;
mod spaces;
pub mod summary;

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use burn::prelude::*;
use indicatif::{ProgressBar, ProgressStyle};
use pwf_analyzer::sources::SourceArgs;
use pwf_embed::classify::FitConfig;
use pwf_embed::fine_tune::FineTuneConfig;
use pwf_embed::mlp::Mlp;
use pwf_embed::net::{head_shape, EmbeddingNet, ImageSet};
use pwf_embed::train::{embed_all, train, Progress, TrainConfig};
use pwf_embed::trunk::{Trunk, TrunkKind};
use pwf_embed::{preprocess, weights};
use rayon::prelude::*;

use dataset::Sample;
use protocol::{HeldOut, Predictor, Score, Split, Task};
use spaces::Metric;

/// Options of `pwf eval`.
#[derive(Debug, clap::Args)]
pub struct EvalArgs {
    /// Recordings: MCAP files, or directories of them.
    #[arg(long, required_unless_present = "world", conflicts_with = "world", num_args = 1..)]
    pub data: Vec<PathBuf>,
    /// Evaluate the simulated world of this seed directly, with no
    /// recording: its trials (chosen as `pwf rig up` chooses them) computed
    /// without the fabric, in minutes. For tuning the world; report the
    /// tables of recordings.
    #[arg(long, value_name = "SEED")]
    pub world: Option<u64>,
    #[command(
        flatten,
        next_help_heading = "The simulated world's trials (with --world)"
    )]
    pub protocol: pwf_agents::conductor::ProtocolArgs,
    /// Report directory.
    #[arg(long)]
    pub out: PathBuf,
    /// The image trunk: efficientnet-lite0 or resnet34.
    #[arg(long, default_value = "efficientnet-lite0")]
    pub trunk: TrunkKind,
    /// The trunk's pretrained weights (.pth, .pt or .safetensors); by
    /// default EfficientNet-Lite0's come from its Python package, found
    /// through the interpreter `PWF_PYTHON` (default `python3`).
    #[arg(long, value_name = "FILE")]
    pub trunk_weights: Option<PathBuf>,
    /// Train the trunk too (end to end) instead of freezing it and training
    /// on its cached features; slow on a CPU.
    #[arg(long)]
    pub fine_tune: bool,
    /// Add the paper's image baseline as the paper trained it: the trunk
    /// fine-tuned on each task's labels (food type, slice type and width;
    /// the leave-one-food-out tasks would fine-tune once a fold, and are
    /// left out). Slow on a CPU: about a second per training image, epoch
    /// and task on a 2-core machine, so hours for the full set; the
    /// report's stages time it.
    #[arg(long)]
    pub fine_tuned_baseline: bool,
    /// Epochs of the fine-tuned baseline.
    #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u64).range(1..))]
    pub fine_tune_epochs: u64,
    /// Square input size of the trunk, px: the trunk's native 224, or 160
    /// for live models that must be cheaper (measured on the full set:
    /// about 10 points less hardness, a third less inference).
    #[arg(long, default_value_t = 224)]
    pub input_size: u32,
    /// Triplets per step.
    #[arg(long, default_value_t = 64)]
    pub batch: usize,
    /// Epochs of embedding training.
    #[arg(long, default_value_t = 30)]
    pub epochs: usize,
    /// Adam learning rate of embedding training.
    #[arg(long, default_value_t = 1e-3)]
    pub lr: f64,
    /// Seeds the split, the initial weights and the triplets.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Evaluation seeds (SEED, SEED+1, …): the splits, embeddings and
    /// classifiers are made again with each, and every cell reports the
    /// mean with its 95 % interval. The live models and figures are the
    /// first seed's.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..))]
    pub seeds: u64,
    /// What the split of food type, slice type and width holds out: a whole
    /// slice of every food (its trials are near-copies), or one trial of
    /// every slice.
    #[arg(long, value_enum, default_value_t = protocol::SplitBy::Slice)]
    pub split: protocol::SplitBy,
    /// Full-batch Adam steps of each classifier.
    #[arg(long, default_value_t = 300)]
    pub classifier_steps: usize,
    /// Name of the overhead camera agent.
    #[arg(long, default_value = "cam-overhead")]
    pub camera: String,
    /// Checkpoint directory of the embedding training (a run resumes from
    /// the checkpoints of the same configuration); default OUT/checkpoints.
    #[arg(long)]
    pub checkpoints: Option<PathBuf>,
    #[command(flatten)]
    pub sources: SourceArgs,
}

/// Wall time of each stage, s.
#[derive(Default, serde::Serialize)]
pub struct Stages(Vec<(String, f64)>);

impl Stages {
    fn time<T>(&mut self, name: &str, work: impl FnOnce() -> Result<T>) -> Result<T> {
        let start = Instant::now();
        let value = work()?;
        let seconds = start.elapsed().as_secs_f64();
        eprintln!("{name}: {seconds:.1} s");
        self.0.push((name.to_owned(), seconds));
        Ok(value)
    }
}

/// One row of a table: what was scored, and its score on each task.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct Row {
    /// Row label.
    pub name: String,
    /// Scores by task.
    pub scores: Vec<(Task, Score)>,
}

impl Row {
    /// One table's rows over the evaluation seeds (each seed's rows in the
    /// same order): each score the seeds' mean, with its interval.
    pub(crate) fn over_seeds<'r>(seeds: impl Iterator<Item = &'r [Row]>) -> Vec<Row> {
        let seeds: Vec<&[Row]> = seeds.collect();
        seeds[0]
            .iter()
            .enumerate()
            .map(|(i, row)| Row {
                name: row.name.clone(),
                scores: row
                    .scores
                    .iter()
                    .enumerate()
                    .map(|(j, (task, _))| {
                        let scores: Vec<Score> = seeds
                            .iter()
                            .map(|rows| {
                                let (same_task, score) = &rows[i].scores[j];
                                debug_assert!(rows[i].name == row.name && same_task == task);
                                score.clone()
                            })
                            .collect();
                        (*task, Score::over_seeds(&scores))
                    })
                    .collect(),
            })
            .collect()
    }
}

fn bar(len: u64, what: &str) -> ProgressBar {
    let bar = ProgressBar::new(len).with_message(what.to_owned());
    bar.set_style(
        ProgressStyle::with_template("{msg:>22} [{bar:30}] {pos}/{len} {elapsed_precise} {prefix}")
            .expect("a valid template")
            .progress_chars("=> "),
    );
    bar
}

/// The trunk with its pretrained weights.
fn pretrained_trunk(args: &EvalArgs, device: &Device) -> Result<Trunk> {
    let path = match (&args.trunk_weights, args.trunk) {
        (Some(path), _) => path.clone(),
        (None, TrunkKind::EfficientnetLite0) => {
            let python = std::env::var_os("PWF_PYTHON").map_or_else(|| PathBuf::from("python3"), PathBuf::from);
            weights::packaged_efficientnet_lite0(&python)?
        }
        (None, TrunkKind::Resnet34) => bail!(
            "resnet34 needs ImageNet weights: pass --trunk-weights FILE (torchvision's .pth or .safetensors)"
        ),
    };
    let mut trunk = Trunk::new(args.trunk, device);
    let loaded = weights::load(&mut trunk, &path)?;
    eprintln!(
        "{}: {} tensors from {}",
        args.trunk,
        loaded.applied,
        path.display()
    );
    Ok(trunk)
}

/// The frozen trunk's features of every image, in batches (`trunk` folded
/// for speed, as the live analyzer runs it).
fn trunk_features(trunk: &Trunk, samples: &[Sample], size: u32, device: &Device) -> Vec<Vec<f32>> {
    let progress = bar(samples.len() as u64, "trunk features");
    let dim = trunk.kind().feature_dim();
    let mut rows = Vec::with_capacity(samples.len());
    for chunk in samples.chunks(16) {
        let images: Vec<&image::RgbImage> = chunk.iter().map(|s| &s.image).collect();
        let features = trunk.features(preprocess::batch(&images, size, trunk.kind(), device));
        let values: Vec<f32> = features.into_data().try_into_vec().expect("float features");
        rows.extend(values.chunks(dim).map(<[f32]>::to_vec));
        progress.inc(chunk.len() as u64);
    }
    progress.finish();
    rows
}

/// A trained embedding, of either training mode (a handful live at once,
/// so their sizes do not matter).
#[allow(clippy::large_enum_variant)]
enum Embedder {
    /// The head over the frozen trunk's features.
    Head(Mlp),
    /// Trunk and head, fine-tuned.
    Net(EmbeddingNet),
}

/// One table's samples, their trunk features and its split.
struct Table<'a> {
    name: &'static str,
    samples: Vec<&'a Sample>,
    features: Vec<Vec<f32>>,
    split: Split,
}

impl<'a> Table<'a> {
    fn new(
        name: &'static str,
        all: &'a [Sample],
        features: &[Vec<f32>],
        keep: impl Fn(&Sample) -> bool,
        by: protocol::SplitBy,
        seed: u64,
    ) -> Self {
        let chosen: Vec<usize> = (0..all.len()).filter(|&i| keep(&all[i])).collect();
        let samples: Vec<&Sample> = chosen.iter().map(|&i| &all[i]).collect();
        let split = protocol::split(&samples, by, seed);
        Self {
            name,
            features: chosen.iter().map(|&i| features[i].clone()).collect(),
            samples,
            split,
        }
    }
}

/// What the embedding stage needs besides a table.
struct Training<'a> {
    args: &'a EvalArgs,
    trunk: &'a Trunk,
    config: TrainConfig,
}

impl Training<'_> {
    /// Trains an embedding with `metric`'s triplets among the table's
    /// training samples.
    fn train(&self, metric: Metric, table: &Table) -> Result<Embedder> {
        let train_samples: Vec<&Sample> = table
            .split
            .train
            .iter()
            .map(|&i| table.samples[i])
            .collect();
        let positives = spaces::positives(metric, &train_samples)?;
        let device = Device::flex().autodiff();
        let head = Mlp::seeded(head_shape(self.args.trunk), self.config.seed, &device);
        let checkpoint = self
            .args
            .checkpoints
            .clone()
            .unwrap_or_else(|| self.args.out.join("checkpoints"))
            .join(format!(
                "{}-{}-seed{}-{:016x}",
                table.name,
                metric.name(),
                self.config.seed,
                self.inputs_fingerprint(&train_samples)
            ));
        let steps = self.config.epochs * train_samples.len().div_ceil(self.config.batch_size);
        let progress = bar(steps as u64, &format!("{} {}", table.name, metric.name()));
        let mut on_step = |p: &Progress| {
            progress.set_prefix(format!("epoch {}/{} loss {:.4}", p.epoch, p.epochs, p.loss));
            progress.set_position(((p.epoch - 1) * p.steps + p.step) as u64);
        };
        let inference = Device::flex();
        let embedder = if self.args.fine_tune {
            let images = ImageSet {
                images: train_samples.iter().map(|s| s.image.clone()).collect(),
                size: self.args.input_size,
            };
            let net = EmbeddingNet::new(self.trunk.clone().to_device(&device).train(), head);
            let trained = train(
                net,
                &images,
                &positives,
                &self.config,
                Some(&checkpoint),
                &mut on_step,
            )?;
            Embedder::Net(trained.model.to_device(&inference))
        } else {
            let rows: Vec<Vec<f32>> = table
                .split
                .train
                .iter()
                .map(|&i| table.features[i].clone())
                .collect();
            let trained = train(
                head,
                &rows[..],
                &positives,
                &self.config,
                Some(&checkpoint),
                &mut on_step,
            )?;
            Embedder::Head(trained.model.to_device(&inference))
        };
        progress.finish();
        Ok(embedder)
    }

    /// What a checkpoint was trained on besides its configuration: the
    /// training trials (ids and `P`, which tell recordings apart), the trunk
    /// and its input, and the mode. A checkpoint
    /// directory is named by it, so a run on other data never resumes one.
    fn inputs_fingerprint(&self, train_samples: &[&Sample]) -> u64 {
        use std::hash::{Hash, Hasher};
        // DefaultHasher's algorithm may change between Rust releases; a
        // changed fingerprint only costs a retraining.
        let mut hasher = std::collections::hash_map::DefaultHasher::new();
        for sample in train_samples {
            sample.features.trial.id.hash(&mut hasher);
            sample.proprio().map(f64::to_bits).hash(&mut hasher);
        }
        (
            self.args.trunk.name(),
            &self.args.trunk_weights,
            self.args.input_size,
            self.args.fine_tune,
        )
            .hash(&mut hasher);
        hasher.finish()
    }

    /// Embeddings of `samples` (with their trunk `features`).
    fn embed(
        &self,
        embedder: &Embedder,
        samples: &[&Sample],
        features: &[Vec<f32>],
    ) -> Vec<Vec<f32>> {
        let device = Device::flex();
        match embedder {
            Embedder::Head(head) => embed_all(head, features, 256, &device),
            Embedder::Net(net) => {
                let images = ImageSet {
                    images: samples.iter().map(|s| s.image.clone()).collect(),
                    size: self.args.input_size,
                };
                embed_all(net, &images, 16, &device)
            }
        }
    }

    /// A head that was never trained: the control row.
    fn untrained(&self) -> Embedder {
        Embedder::Head(Mlp::seeded(
            head_shape(self.args.trunk),
            self.config.seed,
            &Device::flex(),
        ))
    }
}

fn as_f32(rows: &[Vec<f64>]) -> Vec<Vec<f32>> {
    rows.iter()
        .map(|r| r.iter().map(|&v| v as f32).collect())
        .collect()
}

/// Scores every input on every task, leave-one-out tasks with the folds
/// `held_out` makes. The fits are independent and each is seeded, so they
/// run on every core (one fit's small matrices keep burn on one) and give
/// the same scores in any order.
fn score_rows(
    inputs: &[(String, Vec<Vec<f32>>)],
    tasks: &[Task],
    table: &Table,
    fit: &FitConfig,
    held_out: HeldOut,
) -> Vec<Row> {
    let progress = bar(
        (inputs.len() * tasks.len()) as u64,
        &format!("{} classifiers", table.name),
    );
    let rows = inputs
        .par_iter()
        .map(|(name, rows)| Row {
            name: name.clone(),
            scores: tasks
                .par_iter()
                .map(|&task| {
                    let fitted = Predictor::Fitted { inputs: rows, fit };
                    let score =
                        protocol::score(task, fitted, &table.samples, &table.split, held_out);
                    progress.inc(1);
                    (task, score)
                })
                .collect(),
        })
        .collect();
    progress.finish();
    rows
}

/// The rows any classifier must beat: always the training set's commonest
/// class (the width: its mean), and a uniform guess.
fn floor_rows(tasks: &[Task], table: &Table, held_out: HeldOut) -> [Row; 2] {
    let majority = Row {
        name: "Always the majority class (width: the training mean)".into(),
        scores: tasks
            .iter()
            .map(|&task| {
                let majority = Predictor::Majority;
                let score = protocol::score(task, majority, &table.samples, &table.split, held_out);
                (task, score)
            })
            .collect(),
    };
    let chance = Row {
        name: "Chance (a uniform guess)".into(),
        scores: tasks
            .iter()
            .filter_map(|&task| {
                let value = protocol::chance(task, &table.samples)?;
                Some((task, Score::single(value, 0, 0)))
            })
            .collect(),
    };
    [majority, chance]
}

/// The paper's image baseline as the paper trained it: the trunk
/// fine-tuned on each of Table 1's tasks of one split (food type, slice
/// type, width). A leave-one-food-out task would fine-tune once a fold,
/// 21 times the cost on a CPU, and is left out.
fn fine_tuned_row(training: &Training, table: &Table) -> Row {
    let images = ImageSet {
        images: table.samples.iter().map(|s| s.image.clone()).collect(),
        size: training.args.input_size,
    };
    let config = fine_tune_config(training.args, training.config.seed);
    let tasks: Vec<Task> = Task::TABLE1
        .into_iter()
        .filter(|task| !task.leave_one_food_out())
        .collect();
    let progress = bar(
        tasks.len() as u64,
        &format!("{} fine-tuned baseline", table.name),
    );
    let scores = tasks
        .par_iter()
        .map(|&task| {
            let predictor = Predictor::FineTuned {
                images: &images,
                trunk: training.trunk,
                config: &config,
            };
            let score =
                protocol::score(task, predictor, &table.samples, &table.split, HeldOut::Food);
            progress.inc(1);
            (task, score)
        })
        .collect();
    progress.finish();
    Row {
        name: fine_tuned_row_name(training.args.trunk),
        scores,
    }
}

/// How the fine-tuned baseline trains with evaluation seed `seed`.
fn fine_tune_config(args: &EvalArgs, seed: u64) -> FineTuneConfig {
    FineTuneConfig {
        epochs: args.fine_tune_epochs as usize,
        seed,
        ..FineTuneConfig::default()
    }
}

/// The frozen image baseline's row in the tables (the paper's ResNet row).
fn frozen_row_name(trunk: TrunkKind) -> String {
    format!("ResNet baseline: {trunk} + MLP")
}

/// The fine-tuned baseline's row in the tables.
fn fine_tuned_row_name(trunk: TrunkKind) -> String {
    format!("Trunk fine-tuned on the labels: {trunk}")
}

/// The row of a metric's embedding in the tables.
fn embedding_row_name(metric: Metric) -> String {
    format!("Embedding, {}", metric.name())
}

/// Embeds and scores a table: an embedding per metric, then the baselines;
/// a set of rows for each way of holding out in `held_outs`.
#[allow(clippy::too_many_arguments)]
fn evaluate(
    training: &Training,
    table: &Table,
    metrics: &[Metric],
    tasks: &[Task],
    control: bool,
    fit: &FitConfig,
    held_outs: &[HeldOut],
    stages: &mut Stages,
) -> Result<(Vec<Vec<Row>>, Vec<Embedder>)> {
    let seed = training.config.seed;
    let embedders = stages.time(&format!("embeddings ({}, seed {seed})", table.name), || {
        metrics
            .iter()
            .map(|&m| training.train(m, table))
            .collect::<Result<Vec<_>>>()
    })?;
    let mut inputs: Vec<(String, Vec<Vec<f32>>)> = metrics
        .iter()
        .zip(&embedders)
        .map(|(m, e)| {
            (
                embedding_row_name(*m),
                training.embed(e, &table.samples, &table.features),
            )
        })
        .collect();
    if control {
        let untrained = training.untrained();
        inputs.push((
            "Untrained embedding (control)".into(),
            training.embed(&untrained, &table.samples, &table.features),
        ));
    }
    inputs.push((frozen_row_name(training.args.trunk), table.features.clone()));
    inputs.push((
        "Classifier w/ A_play".into(),
        as_f32(&spaces::a_play_space(&table.samples)?),
    ));
    if metrics.contains(&Metric::ACut) {
        inputs.push((
            "Classifier w/ A_cut".into(),
            as_f32(&spaces::a_cut_space(&table.samples)?),
        ));
    }
    let rows = stages.time(
        &format!("classifiers ({}, seed {seed})", table.name),
        || {
            Ok(held_outs
                .iter()
                .map(|&held_out| {
                    let mut rows = score_rows(&inputs, tasks, table, fit, held_out);
                    rows.extend(floor_rows(tasks, table, held_out));
                    rows
                })
                .collect())
        },
    )?;
    Ok((rows, embedders))
}

/// What every evaluation seed evaluates: the samples, their trunk
/// features, Table 1's metrics and the foods that come boiled too.
struct Inputs<'a> {
    args: &'a EvalArgs,
    trunk: &'a Trunk,
    samples: &'a [Sample],
    features: &'a [Vec<f32>],
    table1_metrics: &'a [Metric],
    boiled: std::collections::BTreeSet<&'a str>,
}

/// Table 2's rows leaving one food out, and leaving one food item out.
type Table2Rows = (Vec<Row>, Vec<Row>);

/// One evaluation seed's tables, and what its first table trained.
struct SeedRun<'a> {
    training: Training<'a>,
    table1: Table<'a>,
    rows1: Vec<Row>,
    embedders1: Vec<Embedder>,
    /// Table 2 leaving one food out, and one food item out; `None` without
    /// boiled foods.
    rows2: Option<Table2Rows>,
    fit: FitConfig,
}

/// The paper's findings on a Table 1 and Table 2 (both ways; the paper's
/// is leave one item out).
fn findings_of(rows1: &[Row], rows2: Option<&Table2Rows>) -> Vec<findings::Finding> {
    findings::check(
        &paper::Cells::of_rows(rows1),
        rows2
            .map(|(_, by_item)| paper::Cells::of_rows(by_item))
            .as_ref(),
    )
}

impl<'a> Inputs<'a> {
    /// Both tables with `seed`'s splits, embeddings and classifiers.
    fn evaluate(&self, seed: u64, stages: &mut Stages) -> Result<SeedRun<'a>> {
        let args = self.args;
        let training = Training {
            args,
            trunk: self.trunk,
            config: TrainConfig {
                epochs: args.epochs,
                batch_size: args.batch,
                learning_rate: args.lr,
                seed,
                margin: 1.0,
            },
        };
        let fit = FitConfig {
            steps: args.classifier_steps,
            seed,
            ..FitConfig::default()
        };
        let table1 = Table::new(
            "table1",
            self.samples,
            self.features,
            |s| !s.features.trial.cooked,
            args.split,
            seed,
        );
        let (rows1, embedders1) = evaluate(
            &training,
            &table1,
            self.table1_metrics,
            &Task::TABLE1,
            true,
            &fit,
            &[HeldOut::Food],
            stages,
        )?;
        let mut rows1 = rows1.into_iter().next().expect("one held-out way");
        if args.fine_tuned_baseline {
            let row = stages.time(
                &format!("fine-tuned baseline (table1, seed {seed})"),
                || Ok(fine_tuned_row(&training, &table1)),
            )?;
            // Beside the frozen baseline it is the other way of training.
            let after_frozen = rows1
                .iter()
                .position(|r| r.name == frozen_row_name(args.trunk))
                .map_or(rows1.len(), |i| i + 1);
            rows1.insert(after_frozen, row);
        }
        let rows2 = if self.boiled.is_empty() {
            None
        } else {
            let table2 = Table::new(
                "table2",
                self.samples,
                self.features,
                |s| self.boiled.contains(s.features.trial.food.as_str()),
                args.split,
                seed,
            );
            let (mut ways, _) = evaluate(
                &training,
                &table2,
                &Metric::TABLE2,
                &Task::TABLE2,
                false,
                &fit,
                &[HeldOut::Food, HeldOut::Item],
                stages,
            )?;
            let by_item = ways.pop().expect("two held-out ways");
            let by_food = ways.pop().expect("two held-out ways");
            Some((by_food, by_item))
        };
        Ok(SeedRun {
            training,
            table1,
            rows1,
            embedders1,
            rows2,
            fit,
        })
    }
}

/// Runs `pwf eval`.
pub fn run(args: &EvalArgs) -> Result<()> {
    let mut stages = Stages::default();
    let data = stages.time("load", || match args.world {
        Some(seed) => {
            if args.protocol.cutting {
                bail!("--world does not cut: A_cut comes from recordings made with --cutting");
            }
            Ok(dataset::simulated(seed, &args.protocol.trials()?))
        }
        None => {
            let files = dataset::recordings(&args.data)?;
            let sources = args.sources.sources()?;
            dataset::load(&files, &sources, &args.camera)
        }
    })?;
    for (id, reason) in &data.dropped {
        eprintln!("left out {id}: {reason}");
    }
    let samples = &data.samples;
    let raw_count = samples.iter().filter(|s| !s.features.trial.cooked).count();
    if raw_count < 4 {
        bail!("{raw_count} usable trials of raw foods: the evaluation needs at least 4");
    }
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let device = Device::flex();
    let trunk = pretrained_trunk(args, &device)?;
    let features = stages.time("trunk", || {
        let folded = trunk.clone().folded();
        Ok(trunk_features(&folded, samples, args.input_size, &device))
    })?;
    let raw: Vec<&Sample> = samples
        .iter()
        .filter(|s| !s.features.trial.cooked)
        .collect();
    let cut = raw.iter().filter(|s| s.a_cut().is_some()).count();
    let without_a_cut = match (cut, raw.len()) {
        (0, _) => Some("no cutting data".to_owned()),
        (cut, all) if cut < all => Some(format!("cutting data for {cut} of {all} trials")),
        _ => None,
    };
    if let Some(why) = &without_a_cut {
        eprintln!("A_cut left out of Table 1: {why} (record with pwf rig up --cutting)");
    }
    let table1_metrics: Vec<Metric> = Metric::TABLE1
        .into_iter()
        .filter(|&m| m != Metric::ACut || without_a_cut.is_none())
        .collect();
    let boiled: std::collections::BTreeSet<&str> = samples
        .iter()
        .filter(|s| s.features.trial.cooked)
        .map(|s| s.features.trial.food.as_str())
        .collect();
    let inputs = Inputs {
        args,
        trunk: &trunk,
        samples,
        features: &features,
        table1_metrics: &table1_metrics,
        boiled,
    };
    let runs = (args.seed..args.seed + args.seeds)
        .map(|seed| inputs.evaluate(seed, &mut stages))
        .collect::<Result<Vec<_>>>()?;
    let first = &runs[0];
    let rows1 = Row::over_seeds(runs.iter().map(|r| &r.rows1[..]));
    let rows2 = first.rows2.as_ref().map(|_| {
        let table2 = |pick: fn(&Table2Rows) -> &[Row]| {
            Row::over_seeds(
                runs.iter()
                    .map(|r| pick(r.rows2.as_ref().expect("every seed has Table 2"))),
            )
        };
        (
            table2(|(by_food, _)| by_food),
            table2(|(_, by_item)| by_item),
        )
    });
    let training = &first.training;

    stages.time("figures", || {
        let all: Vec<&Sample> = samples.iter().collect();
        let audio = spaces::a_play_space(&all)?;
        figures::pca_scatter(
            &args.out.join("fig_audio_pca.png"),
            "A_play: top 3 principal components",
            &audio,
            &all,
        )?;
        let embedded = training.embed(&first.embedders1[0], &all, &features);
        let embedded: Vec<Vec<f64>> = embedded
            .iter()
            .map(|r| r.iter().map(|&v| f64::from(v)).collect())
            .collect();
        let projected = spaces::pca_rows(&embedded, 3)?;
        figures::pca_scatter(
            &args.out.join("fig_embeddings_pca.png"),
            "A_play embeddings: top 3 principal components",
            &projected,
            &all,
        )
    })?;
    let models_dir = args.out.join("models");
    let live_summary = if args.fine_tune {
        eprintln!(
            "live models: not written with --fine-tune (each metric's network has a trunk of its own, \
             and five trunks per image would be far over the live budget of 50 ms)"
        );
        None
    } else {
        Some(stages.time("live models", || {
            live::write(
                &models_dir,
                training,
                &first.table1,
                &table1_metrics,
                &first.embedders1,
                &first.rows1,
                &first.fit,
            )
        })?)
    };
    // On the means, and held or not in each seed.
    let findings = findings::with_seeds(
        findings_of(&rows1, rows2.as_ref()),
        runs.iter().map(|r| findings_of(&r.rows1, r.rows2.as_ref())),
    );
    let closeness = findings::closeness(
        &paper::Cells::of_rows(&rows1),
        rows2
            .as_ref()
            .map(|(_, by_item)| paper::Cells::of_rows(by_item))
            .as_ref(),
        findings::NEAR_POINTS,
    );
    report::write(
        &args.out,
        &report::Report {
            trunk: args.trunk,
            fine_tune: args.fine_tune,
            fine_tuned_baseline: args
                .fine_tuned_baseline
                .then(|| fine_tune_config(args, args.seed)),
            samples,
            dropped: &data.dropped,
            split: &first.table1.split,
            split_by: args.split,
            table1: &rows1,
            without_a_cut: without_a_cut.as_deref(),
            table2: rows2
                .as_ref()
                .map(|(by_food, by_item)| (&by_food[..], &by_item[..])),
            stages: &stages,
            training: &training.config,
            fit: &first.fit,
            seeds: args.seed..args.seed + args.seeds,
            world_seeds: &data.world_seeds,
            closeness: &closeness,
            findings: &findings,
        },
    )?;
    let (held, checked) = findings::tally(&findings);
    println!("the paper's findings: {held} of 12 hold ({checked} could be checked)");
    for f in &findings {
        let mark = match f.held {
            Some(true) => "holds",
            Some(false) => "does not hold",
            None => "not checked",
        };
        println!("  {:>2}. {mark}: {} [{}]", f.number, f.statement, f.numbers);
    }
    println!("{closeness}");
    if let Some(summary) = live_summary {
        println!(
            "live models → {} ({})",
            models_dir.display(),
            summary.join("; ")
        );
    }
    println!("report → {}: table1.md, table2.md, findings.md, results.json, fig_audio_pca.png, fig_embeddings_pca.png", args.out.display());
    Ok(())
}
