//! Discrete Dynamic Movement Primitives: the knife's slicing skills,
//! learned from kinesthetic demonstrations.
//!
//! A DMP is a critically damped spring pulled towards a goal `g`, shaped on
//! the way by a learned forcing term that fades with a canonical phase `x`.
//! pwf uses the formulation of Hoffmann et al. (2009), which, unlike the
//! original one, stays well behaved when a new goal is close to the start or
//! on the other side of it. In time `s = t / τ`, normalised by the skill's
//! duration `τ`, per dimension:
//!
//! ```text
//! x' = −α x                                  canonical system, x(0) = 1
//! v' = K (g − y) − D v − K (g − y₀) x + K f(x)
//! y' = v
//! f(x) = Σᵢ wᵢ ψᵢ(x) x / Σᵢ ψᵢ(x),           ψᵢ(x) = exp(−hᵢ (x − cᵢ)²)
//! ```
//!
//! with `D = 2√K` (critical damping) and Gaussian basis functions whose
//! centres `cᵢ` are spread evenly in time along the phase. As `x` decays the
//! forcing term vanishes, so every rollout settles on its goal with no
//! steady-state error, whatever the weights.
//!
//! **Fitting.** The system is linear in its weights: a rollout is the
//! unforced response plus `Σ wᵢ Yᵢ(s)`, where `Yᵢ` is the response to basis
//! function `i` alone. [`Dmp::fit`] integrates each `Yᵢ` once and solves for
//! the weights by ridge regression on the demonstrated *positions* of every
//! demonstration at once. This fits exactly what a rollout reproduces and,
//! unlike regressing a forcing term computed from the demonstration's second
//! derivative, needs no numerical differentiation of noisy data.
//!
//! **Rollout** ([`Dmp::rollout`]) takes a new start (position and velocity),
//! goal and duration; [`chain`] runs several rollouts back to back, each
//! starting where the previous one ended, velocity included, as the knife
//! chains slicing strokes until it is through the food.

use nalgebra::{DMatrix, DVector};

/// Why a demonstration or a rollout was refused.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum DmpError {
    /// Nothing to fit.
    #[error("no demonstration to fit")]
    NoDemonstration,
    /// A trajectory needs a start and an end.
    #[error("demonstration {demo} has {samples} sample(s); a DMP needs at least 2")]
    TooFewSamples {
        /// Index of the demonstration.
        demo: usize,
        /// Samples it has.
        samples: usize,
    },
    /// Times must grow, or the skill's duration means nothing.
    #[error(
        "demonstration {demo}: time {t_s} s at sample {sample} does not follow the one before"
    )]
    TimeNotIncreasing {
        /// Index of the demonstration.
        demo: usize,
        /// Index of the sample.
        sample: usize,
        /// Its time, s.
        t_s: f64,
    },
    /// NaN or infinity in the input.
    #[error("{what}: {value} is not a finite number")]
    NonFinite {
        /// Which input.
        what: String,
        /// The value.
        value: f64,
    },
    /// Positions of differing dimension.
    #[error("{what} has {found} dimension(s); expected {expected}")]
    DimensionMismatch {
        /// Which input.
        what: String,
        /// Dimensions found.
        found: usize,
        /// Dimensions expected.
        expected: usize,
    },
    /// A rollout must last some time and be sampled.
    #[error("{what} must be positive, not {value}")]
    NotPositive {
        /// Which parameter.
        what: &'static str,
        /// Its value.
        value: f64,
    },
    /// A configuration that cannot fit.
    #[error("invalid DMP configuration: {0}")]
    Config(&'static str),
    /// A demonstration's CSV that does not parse as CSV.
    #[error("demonstration CSV: {0}")]
    Csv(String),
}

/// One demonstrated trajectory: positions (one row per sample, one column
/// per dimension) at increasing times.
#[derive(Debug, Clone, PartialEq)]
pub struct Demonstration {
    times_s: Vec<f64>,
    positions: DMatrix<f64>,
}

impl Demonstration {
    /// A demonstration from its sample times and positions (`positions[k]`
    /// is the position at `times_s[k]`). Validated by [`Dmp::fit`].
    pub fn new(times_s: Vec<f64>, positions: Vec<Vec<f64>>) -> Result<Self, DmpError> {
        let dims = positions.first().map_or(0, Vec::len);
        for (k, p) in positions.iter().enumerate() {
            if p.len() != dims {
                return Err(DmpError::DimensionMismatch {
                    what: format!("sample {k}"),
                    found: p.len(),
                    expected: dims,
                });
            }
        }
        if times_s.len() != positions.len() {
            return Err(DmpError::DimensionMismatch {
                what: "the list of times".into(),
                found: times_s.len(),
                expected: positions.len(),
            });
        }
        let positions = DMatrix::from_fn(positions.len(), dims, |r, c| positions[r][c]);
        Ok(Self { times_s, positions })
    }

    /// Reads a CSV of `t_s` then one column per dimension, with a header
    /// line (the format of the shipped demonstrations).
    pub fn from_csv(text: &str) -> Result<Self, DmpError> {
        let mut times = Vec::new();
        let mut positions = Vec::new();
        let mut reader = csv::ReaderBuilder::new()
            .trim(csv::Trim::All)
            .from_reader(text.as_bytes());
        for record in reader.records() {
            let record = record.map_err(|e| DmpError::Csv(e.to_string()))?;
            let values: Vec<f64> = record
                .iter()
                .map(|field| field.parse::<f64>().unwrap_or(f64::NAN))
                .collect();
            if let Some(bad) = values.iter().find(|v| !v.is_finite()) {
                return Err(DmpError::NonFinite {
                    what: format!("line {}", record.position().map_or(0, |p| p.line())),
                    value: *bad,
                });
            }
            times.push(values[0]);
            positions.push(values[1..].to_vec());
        }
        Self::new(times, positions)
    }

    /// Samples in the demonstration.
    pub fn len(&self) -> usize {
        self.times_s.len()
    }

    /// Whether it has no samples.
    pub fn is_empty(&self) -> bool {
        self.times_s.is_empty()
    }

    /// Dimensions of each position.
    pub fn dims(&self) -> usize {
        self.positions.ncols()
    }

    /// The sample times, s.
    pub fn times_s(&self) -> &[f64] {
        &self.times_s
    }

    /// Position of sample `k`.
    pub fn position(&self, k: usize) -> Vec<f64> {
        self.positions.row(k).iter().copied().collect()
    }

    /// Duration from first to last sample, s.
    pub fn duration_s(&self) -> f64 {
        self.times_s[self.len() - 1] - self.times_s[0]
    }

    fn validate(&self, demo: usize, dims: usize) -> Result<(), DmpError> {
        if self.len() < 2 {
            return Err(DmpError::TooFewSamples {
                demo,
                samples: self.len(),
            });
        }
        if self.dims() != dims {
            return Err(DmpError::DimensionMismatch {
                what: format!("demonstration {demo}"),
                found: self.dims(),
                expected: dims,
            });
        }
        for (k, &t) in self.times_s.iter().enumerate() {
            check_finite(&format!("demonstration {demo}, time of sample {k}"), t)?;
            if k > 0 && t <= self.times_s[k - 1] {
                return Err(DmpError::TimeNotIncreasing {
                    demo,
                    sample: k,
                    t_s: t,
                });
            }
        }
        for (k, row) in self.positions.row_iter().enumerate() {
            for &v in row.iter() {
                check_finite(&format!("demonstration {demo}, sample {k}"), v)?;
            }
        }
        Ok(())
    }
}

fn check_finite(what: &str, value: f64) -> Result<(), DmpError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(DmpError::NonFinite {
            what: what.to_owned(),
            value,
        })
    }
}

fn check_positive(what: &'static str, value: f64) -> Result<(), DmpError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(DmpError::NotPositive { what, value })
    }
}

/// The DMP's fixed parameters: how many basis functions and how stiff.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DmpConfig {
    /// Gaussian basis functions per dimension.
    pub basis: usize,
    /// Canonical decay `α`: the phase is `e^{−α}` at the end of the skill.
    pub alpha: f64,
    /// Spring stiffness `K` in normalised time (damping is critical).
    pub stiffness: f64,
    /// Ridge penalty, relative to the mean diagonal of the normal equations.
    pub ridge: f64,
}

impl Default for DmpConfig {
    /// 40 basis functions, the phase at 1 % at the end, and a spring whose
    /// settling time is a fifth of the skill: enough to follow a sawing
    /// stroke to well under a millimetre.
    fn default() -> Self {
        Self {
            basis: 40,
            alpha: 4.6,
            stiffness: 400.0,
            ridge: 1e-9,
        }
    }
}

impl DmpConfig {
    fn validate(&self) -> Result<(), DmpError> {
        if self.basis < 2 {
            return Err(DmpError::Config("at least 2 basis functions"));
        }
        for (what, value) in [
            ("alpha", self.alpha),
            ("stiffness", self.stiffness),
            ("ridge", self.ridge),
        ] {
            check_positive(what, value)?;
        }
        Ok(())
    }

    fn damping(&self) -> f64 {
        2.0 * self.stiffness.sqrt()
    }

    /// Centres and widths of the basis functions, evenly spaced in time.
    fn basis_functions(&self) -> (Vec<f64>, Vec<f64>) {
        let n = self.basis;
        let centres: Vec<f64> = (0..n)
            .map(|i| (-self.alpha * i as f64 / (n - 1) as f64).exp())
            .collect();
        let widths = (0..n)
            .map(|i| {
                let gap = if i + 1 < n {
                    centres[i] - centres[i + 1]
                } else {
                    centres[i - 1] - centres[i]
                };
                1.0 / (gap * gap)
            })
            .collect();
        (centres, widths)
    }
}

/// Where a rollout starts: position and velocity (per second), per dimension.
#[derive(Debug, Clone, PartialEq)]
pub struct State {
    /// Position.
    pub position: Vec<f64>,
    /// Velocity, per second.
    pub velocity: Vec<f64>,
}

impl State {
    /// At rest at `position`.
    pub fn at_rest(position: Vec<f64>) -> Self {
        let velocity = vec![0.0; position.len()];
        Self { position, velocity }
    }
}

/// A rolled-out trajectory, sampled at a fixed rate.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    /// Sample times, s from the start of the (first) rollout.
    pub times_s: Vec<f64>,
    /// Positions, one row per sample.
    pub positions: DMatrix<f64>,
    /// Velocities per second, one row per sample.
    pub velocities: DMatrix<f64>,
}

impl Trajectory {
    /// The state at the last sample: where a chained rollout goes on from.
    pub fn end(&self) -> State {
        let last = self.times_s.len() - 1;
        State {
            position: self.positions.row(last).iter().copied().collect(),
            velocity: self.velocities.row(last).iter().copied().collect(),
        }
    }

    /// Position of sample `k`.
    pub fn position(&self, k: usize) -> Vec<f64> {
        self.positions.row(k).iter().copied().collect()
    }
}

/// What a rollout is asked for.
#[derive(Debug, Clone, PartialEq)]
pub struct Rollout {
    /// Start state.
    pub start: State,
    /// Goal position.
    pub goal: Vec<f64>,
    /// The skill's duration `τ`, s.
    pub duration_s: f64,
    /// How long to integrate, s: the duration, or more to see it settle.
    pub until_s: f64,
    /// Output rate, Hz.
    pub rate_hz: f64,
}

/// A fitted DMP: its configuration and one weight vector per dimension.
#[derive(Debug, Clone, PartialEq)]
pub struct Dmp {
    config: DmpConfig,
    centres: Vec<f64>,
    widths: Vec<f64>,
    /// One row per dimension, one column per basis function.
    weights: DMatrix<f64>,
}

/// Integration steps per unit of normalised time (RK4): the spring's period
/// is about 0.3 of that unit, so this resolves it to ~1e-9 of the stroke.
const STEPS_PER_UNIT: f64 = 2000.0;

/// The points at which RK4 evaluates the forcing term on its way through a
/// list of normalised times, with every basis function's activation there.
/// The activations are most of the work of integrating a DMP, and they do
/// not depend on the start, the goal or the weights: worked out once, they
/// serve every dimension of a rollout and every basis function of a fit.
struct PhaseGrid {
    /// The normalised times it reaches.
    times: Vec<f64>,
    /// For each requested time, the RK4 steps that reach it and their length.
    segments: Vec<(usize, f64)>,
    /// The canonical phase `x` at each point. A segment of `n` steps from `s`
    /// holds `s`, then `s + h/2` and `s + h` for each step.
    x: Vec<f64>,
    /// `ψᵢ(x)` at each point, a row of `basis` values per point.
    psi: Vec<f64>,
    /// `Σᵢ ψᵢ(x)` at each point.
    total: Vec<f64>,
    basis: usize,
}

impl PhaseGrid {
    fn new(dmp: &Dmp, times: &[f64]) -> Self {
        let alpha = dmp.config.alpha;
        let mut grid = Self {
            times: times.to_vec(),
            segments: Vec::with_capacity(times.len()),
            x: Vec::new(),
            psi: Vec::new(),
            total: Vec::new(),
            basis: dmp.config.basis,
        };
        let add = |grid: &mut Self, s: f64| {
            let x = (-alpha * s).exp();
            let mut total = 0.0;
            for i in 0..grid.basis {
                let psi = dmp.psi(x, i);
                grid.psi.push(psi);
                total += psi;
            }
            grid.x.push(x);
            grid.total.push(total);
        };
        let mut s = 0.0;
        for &target in times {
            let steps = ((target - s) * STEPS_PER_UNIT).ceil().max(0.0) as usize;
            let h = if steps > 0 {
                (target - s) / steps as f64
            } else {
                0.0
            };
            if steps > 0 {
                add(&mut grid, s);
            }
            for _ in 0..steps {
                add(&mut grid, s + 0.5 * h);
                add(&mut grid, s + h);
                s += h;
            }
            s = target;
            grid.segments.push((steps, h));
        }
        grid
    }

    /// The forcing term `Σᵢ wᵢ ψᵢ(x) x / Σᵢ ψᵢ(x)` at each point (zero
    /// without weights).
    fn forcing(&self, weights: &[f64]) -> Vec<f64> {
        if weights.is_empty() {
            return vec![0.0; self.x.len()];
        }
        (0..self.x.len())
            .map(|p| {
                let psi = &self.psi[p * self.basis..(p + 1) * self.basis];
                let weighted: f64 = weights
                    .iter()
                    .zip(psi)
                    .fold(0.0, |sum, (w, psi)| sum + w * psi);
                weighted * self.x[p] / self.total[p].max(1e-300)
            })
            .collect()
    }

    /// Basis function `i`'s share of the forcing term at each point, as if
    /// its weight were 1 and every other weight 0.
    fn basis_term(&self, i: usize) -> Vec<f64> {
        (0..self.x.len())
            .map(|p| self.psi[p * self.basis + i] * self.x[p] / self.total[p].max(1e-300))
            .collect()
    }
}

/// A phase grid with the forcing term of each of one DMP's dimensions on
/// it: all that a chain's strokes of one skill and duration share, so that
/// each stroke only integrates its springs.
struct ForcedGrid {
    grid: PhaseGrid,
    /// One forcing term per dimension, at each of the grid's points.
    forcing: Vec<Vec<f64>>,
}

impl ForcedGrid {
    fn new(dmp: &Dmp, times: &[f64]) -> Self {
        let grid = PhaseGrid::new(dmp, times);
        let forcing = dmp
            .weights
            .row_iter()
            .map(|row| grid.forcing(&row.iter().copied().collect::<Vec<f64>>()))
            .collect();
        Self { grid, forcing }
    }
}

/// One dimension's second-order system in normalised time.
struct Spring<'a> {
    dmp: &'a Dmp,
    y0: f64,
    goal: f64,
}

impl Spring<'_> {
    /// The acceleration at point `p` of `grid`, given the forcing there.
    fn acceleration(&self, grid: &PhaseGrid, forcing: &[f64], p: usize, y: f64, v: f64) -> f64 {
        let c = &self.dmp.config;
        c.stiffness * (self.goal - y)
            - c.damping() * v
            - c.stiffness * (self.goal - self.y0) * grid.x[p]
            + c.stiffness * forcing[p]
    }

    /// Integrates from `(y, v)` at `s = 0` through `grid`, with `forcing`
    /// at its points, and returns `(y, v)` at each of its times.
    fn integrate(
        &self,
        grid: &PhaseGrid,
        forcing: &[f64],
        mut y: f64,
        mut v: f64,
    ) -> Vec<(f64, f64)> {
        let a = |p: usize, y: f64, v: f64| self.acceleration(grid, forcing, p, y, v);
        let mut out = Vec::with_capacity(grid.segments.len());
        let mut p = 0;
        for &(steps, h) in &grid.segments {
            for _ in 0..steps {
                let (k1y, k1v) = (v, a(p, y, v));
                let (k2y, k2v) = (
                    v + 0.5 * h * k1v,
                    a(p + 1, y + 0.5 * h * k1y, v + 0.5 * h * k1v),
                );
                let (k3y, k3v) = (
                    v + 0.5 * h * k2v,
                    a(p + 1, y + 0.5 * h * k2y, v + 0.5 * h * k2v),
                );
                let (k4y, k4v) = (v + h * k3v, a(p + 2, y + h * k3y, v + h * k3v));
                y += h / 6.0 * (k1y + 2.0 * k2y + 2.0 * k3y + k4y);
                v += h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v);
                p += 2;
            }
            if steps > 0 {
                // The segment's last point; the next one starts afresh.
                p += 1;
            }
            out.push((y, v));
        }
        out
    }
}

impl Dmp {
    /// Fits one DMP to every demonstration at once (all of the same
    /// dimension), each taken to start at rest at its first sample and aim
    /// at its last.
    pub fn fit(demos: &[Demonstration], config: DmpConfig) -> Result<Self, DmpError> {
        config.validate()?;
        let dims = demos.first().ok_or(DmpError::NoDemonstration)?.dims();
        for (i, demo) in demos.iter().enumerate() {
            demo.validate(i, dims)?;
        }
        let (centres, widths) = config.basis_functions();
        let n = config.basis;
        let mut dmp = Self {
            config,
            centres,
            widths,
            weights: DMatrix::zeros(dims, n),
        };
        // Each basis function's response, on every demonstration's
        // normalised sample times: the same for every dimension.
        let normalised: Vec<Vec<f64>> = demos
            .iter()
            .map(|d| {
                let (t0, tau) = (d.times_s[0], d.duration_s());
                d.times_s.iter().map(|t| (t - t0) / tau).collect()
            })
            .collect();
        let grids: Vec<PhaseGrid> = normalised
            .iter()
            .map(|times| PhaseGrid::new(&dmp, times))
            .collect();
        let rows: usize = demos.iter().map(Demonstration::len).sum();
        let mut design = DMatrix::zeros(rows, n);
        for i in 0..n {
            let mut row = 0;
            for grid in &grids {
                let spring = Spring {
                    dmp: &dmp,
                    y0: 0.0,
                    goal: 0.0,
                };
                for (y, _) in spring.integrate(grid, &grid.basis_term(i), 0.0, 0.0) {
                    design[(row, i)] = y;
                    row += 1;
                }
            }
        }
        let mut normal = design.transpose() * &design;
        let lambda = config.ridge * normal.trace() / n as f64;
        for i in 0..n {
            normal[(i, i)] += lambda;
        }
        let cholesky = normal
            .cholesky()
            .ok_or(DmpError::Config("the ridge system is singular"))?;
        for dim in 0..dims {
            // What the weights must add to the unforced response.
            let mut residual = DVector::zeros(rows);
            let mut row = 0;
            for (demo, grid) in demos.iter().zip(&grids) {
                let column = demo.positions.column(dim);
                let (y0, goal) = (column[0], column[demo.len() - 1]);
                let spring = Spring {
                    dmp: &dmp,
                    y0,
                    goal,
                };
                let unforced = grid.forcing(&[]);
                for (k, (y, _)) in spring
                    .integrate(grid, &unforced, y0, 0.0)
                    .into_iter()
                    .enumerate()
                {
                    residual[row] = column[k] - y;
                    row += 1;
                }
            }
            let w = cholesky.solve(&(design.transpose() * residual));
            dmp.weights.row_mut(dim).copy_from(&w.transpose());
        }
        Ok(dmp)
    }

    /// Dimensions of the positions it moves.
    pub fn dims(&self) -> usize {
        self.weights.nrows()
    }

    fn psi(&self, x: f64, i: usize) -> f64 {
        (-self.widths[i] * (x - self.centres[i]).powi(2)).exp()
    }

    /// Rolls the skill out from a new start to a new goal over a new
    /// duration, sampled at `rate_hz` from 0 to `until_s` inclusive.
    pub fn rollout(&self, rollout: &Rollout) -> Result<Trajectory, DmpError> {
        self.rollout_on(rollout, &mut None)
    }

    /// [`Dmp::rollout`] on `grid` if this DMP built it for the same sample
    /// times (a chain's strokes of one skill and duration share one), else
    /// on a new grid, left in `grid` for the next.
    fn rollout_on(
        &self,
        rollout: &Rollout,
        grid: &mut Option<ForcedGrid>,
    ) -> Result<Trajectory, DmpError> {
        let dims = self.dims();
        for (what, found) in [
            ("the start position", rollout.start.position.len()),
            ("the start velocity", rollout.start.velocity.len()),
            ("the goal", rollout.goal.len()),
        ] {
            if found != dims {
                return Err(DmpError::DimensionMismatch {
                    what: what.into(),
                    found,
                    expected: dims,
                });
            }
        }
        let values = rollout.start.position.iter().chain(&rollout.start.velocity);
        for &v in values.chain(&rollout.goal) {
            check_finite("the rollout's start or goal", v)?;
        }
        check_positive("the duration", rollout.duration_s)?;
        check_positive("the rate", rollout.rate_hz)?;
        if !rollout.until_s.is_finite() || rollout.until_s < rollout.duration_s {
            return Err(DmpError::Config("a rollout runs at least its duration"));
        }
        let tau = rollout.duration_s;
        // A hair of slack, so that 3 s at 100/3 Hz is 100 intervals, not 99.
        let samples = (rollout.until_s * rollout.rate_hz + 1e-9).floor() as usize + 1;
        let times_s: Vec<f64> = (0..samples).map(|k| k as f64 / rollout.rate_hz).collect();
        let normalised: Vec<f64> = times_s.iter().map(|t| t / tau).collect();
        let mut positions = DMatrix::zeros(samples, dims);
        let mut velocities = DMatrix::zeros(samples, dims);
        if grid
            .as_ref()
            .is_none_or(|shared| shared.grid.times != normalised)
        {
            *grid = Some(ForcedGrid::new(self, &normalised));
        }
        let ForcedGrid { grid, forcing } = grid.as_ref().expect("a grid was just made");
        for (dim, forcing) in forcing.iter().enumerate() {
            let y0 = rollout.start.position[dim];
            let spring = Spring {
                dmp: self,
                y0,
                goal: rollout.goal[dim],
            };
            // Velocity per unit of normalised time is τ times that per second.
            let v0 = rollout.start.velocity[dim] * tau;
            for (k, (y, v)) in spring
                .integrate(grid, forcing, y0, v0)
                .into_iter()
                .enumerate()
            {
                positions[(k, dim)] = y;
                velocities[(k, dim)] = v / tau;
            }
        }
        Ok(Trajectory {
            times_s,
            positions,
            velocities,
        })
    }
}

/// One link of a chain: a skill, the goal it aims at and how long it takes.
#[derive(Debug, Clone, Copy)]
pub struct Link<'a> {
    /// The skill.
    pub dmp: &'a Dmp,
    /// Its goal.
    pub goal: &'a [f64],
    /// Its duration, s.
    pub duration_s: f64,
}

/// Runs `links` back to back from `start`: each starts where the one before
/// ended, velocity included, and runs for its duration. Times run on from
/// one link to the next; the joins are not repeated.
pub fn chain(start: State, links: &[Link<'_>], rate_hz: f64) -> Result<Trajectory, DmpError> {
    let first = links.first().ok_or(DmpError::NoDemonstration)?;
    let dims = first.dmp.dims();
    let mut times_s = Vec::new();
    let mut rows: Vec<(Vec<f64>, Vec<f64>)> = Vec::new();
    let mut state = start;
    let mut offset_s = 0.0;
    // The forced phase grid serves every link of the same skill and
    // duration.
    let (mut grid, mut grid_of) = (None, None);
    for (i, link) in links.iter().enumerate() {
        if !grid_of.is_some_and(|dmp| std::ptr::eq(dmp, link.dmp)) {
            grid = None;
        }
        grid_of = Some(link.dmp);
        let rollout = Rollout {
            start: state,
            goal: link.goal.to_vec(),
            duration_s: link.duration_s,
            until_s: link.duration_s,
            rate_hz,
        };
        let part = link.dmp.rollout_on(&rollout, &mut grid)?;
        let skip = usize::from(i > 0);
        for k in skip..part.times_s.len() {
            times_s.push(offset_s + part.times_s[k]);
            let velocity = part.velocities.row(k).iter().copied().collect();
            rows.push((part.position(k), velocity));
        }
        offset_s = *times_s.last().expect("a rollout has samples");
        state = part.end();
    }
    let positions = DMatrix::from_fn(rows.len(), dims, |r, c| rows[r].0[c]);
    let velocities = DMatrix::from_fn(rows.len(), dims, |r, c| rows[r].1[c]);
    Ok(Trajectory {
        times_s,
        positions,
        velocities,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A sawing stroke: forward and back in x while sinking in z, with a
    /// deterministic wobble standing in for a human's noise.
    fn stroke(samples: usize, duration_s: f64, noise_m: f64) -> Demonstration {
        let times: Vec<f64> = (0..samples)
            .map(|k| k as f64 * duration_s / (samples - 1) as f64)
            .collect();
        let positions = times
            .iter()
            .enumerate()
            .map(|(k, t)| {
                let s = t / duration_s;
                let jerk = s * s * s * (10.0 - 15.0 * s + 6.0 * s * s);
                let wobble = noise_m * ((k as f64 * 12.9898).sin() * 43758.5453).fract();
                vec![
                    0.06 * (std::f64::consts::PI * s).sin().powi(2) + wobble,
                    0.002 * (2.0 * std::f64::consts::PI * s).sin(),
                    0.20 - 0.008 * jerk - wobble,
                ]
            })
            .collect();
        Demonstration::new(times, positions).unwrap()
    }

    fn rmse(a: &Trajectory, demo: &Demonstration) -> f64 {
        let mut sum = 0.0;
        for k in 0..demo.len() {
            for d in 0..demo.dims() {
                sum += (a.positions[(k, d)] - demo.positions[(k, d)]).powi(2);
            }
        }
        (sum / demo.len() as f64).sqrt()
    }

    #[test]
    fn a_fitted_dmp_reproduces_its_demonstration_within_a_millimetre() {
        let demo = stroke(301, 1.5, 0.0003);
        let dmp = Dmp::fit(std::slice::from_ref(&demo), DmpConfig::default()).unwrap();
        let replay = dmp
            .rollout(&Rollout {
                start: State::at_rest(demo.position(0)),
                goal: demo.position(demo.len() - 1),
                duration_s: 1.5,
                until_s: 1.5,
                rate_hz: 200.0,
            })
            .unwrap();
        let error = rmse(&replay, &demo);
        assert!(error < 1e-3, "RMSE {error} m");
        // Not a constant: an unforced spring misses the stroke by centimetres.
        let spring = Dmp {
            weights: DMatrix::zeros(3, dmp.config.basis),
            ..dmp.clone()
        };
        let unforced = spring.rollout(&Rollout {
            start: State::at_rest(demo.position(0)),
            goal: demo.position(demo.len() - 1),
            duration_s: 1.5,
            until_s: 1.5,
            rate_hz: 200.0,
        });
        assert!(rmse(&unforced.unwrap(), &demo) > 0.01);
    }

    #[test]
    fn every_shipped_demonstration_is_reproduced_within_a_millimetre() {
        let shipped = [
            include_str!("../data/demonstrations/stroke_1.csv"),
            include_str!("../data/demonstrations/stroke_2.csv"),
            include_str!("../data/demonstrations/stroke_3.csv"),
            include_str!("../data/demonstrations/stroke_4.csv"),
        ];
        for (i, csv) in shipped.iter().enumerate() {
            let demo = Demonstration::from_csv(csv).unwrap();
            assert!(demo.len() > 200 && demo.dims() == 3);
            let dmp = Dmp::fit(std::slice::from_ref(&demo), DmpConfig::default()).unwrap();
            let replay = dmp
                .rollout(&Rollout {
                    start: State::at_rest(demo.position(0)),
                    goal: demo.position(demo.len() - 1),
                    duration_s: demo.duration_s(),
                    until_s: demo.duration_s(),
                    rate_hz: 200.0,
                })
                .unwrap();
            assert_eq!(replay.times_s.len(), demo.len());
            let error = rmse(&replay, &demo);
            println!("stroke_{}: RMSE {:.3} mm", i + 1, error * 1e3);
            assert!(error < 1e-3, "stroke_{}: RMSE {error} m", i + 1);
        }
    }

    #[test]
    fn a_rollout_settles_on_a_new_goal_with_no_steady_state_error() {
        let demo = stroke(301, 1.5, 0.0);
        let dmp = Dmp::fit(std::slice::from_ref(&demo), DmpConfig::default()).unwrap();
        let goal = vec![0.05, -0.03, 0.12];
        let trajectory = dmp
            .rollout(&Rollout {
                start: State::at_rest(vec![0.01, 0.02, 0.25]),
                goal: goal.clone(),
                duration_s: 0.8,
                until_s: 4.0,
                rate_hz: 1000.0,
            })
            .unwrap();
        let end = trajectory.end();
        for (d, g) in goal.iter().enumerate() {
            assert!((end.position[d] - g).abs() < 1e-9, "{end:?}");
            assert!(end.velocity[d].abs() < 1e-7, "{end:?}");
        }
        // It still saws on the way: x goes forward of both start and goal.
        let peak_x = trajectory.positions.column(0).max();
        assert!(peak_x > 0.05 + 0.02, "peak x {peak_x}");
    }

    #[test]
    fn a_slower_rollout_traces_the_same_path() {
        let demo = stroke(301, 1.5, 0.0);
        let dmp = Dmp::fit(std::slice::from_ref(&demo), DmpConfig::default()).unwrap();
        let run = |duration_s: f64| {
            dmp.rollout(&Rollout {
                start: State::at_rest(demo.position(0)),
                goal: demo.position(300),
                duration_s,
                until_s: duration_s,
                rate_hz: 100.0 / duration_s,
            })
            .unwrap()
        };
        let (fast, slow) = (run(1.0), run(3.0));
        assert_eq!(fast.times_s.len(), slow.times_s.len());
        let gap = (&fast.positions - &slow.positions).abs().max();
        assert!(gap < 1e-9, "{gap}");
        let speed_ratio = fast.velocities.column(0).amax() / slow.velocities.column(0).amax();
        assert!((speed_ratio - 3.0).abs() < 1e-6, "{speed_ratio}");
    }

    #[test]
    fn chained_strokes_join_without_a_jump_and_sink_stroke_by_stroke() {
        let demo = stroke(301, 1.5, 0.0);
        let dmp = Dmp::fit(&[demo], DmpConfig::default()).unwrap();
        let goals = [[0.0, 0.0, 0.19], [0.0, 0.0, 0.18], [0.0, 0.0, 0.17]];
        let links: Vec<Link> = goals
            .iter()
            .map(|g| Link {
                dmp: &dmp,
                goal: g,
                duration_s: 1.0,
            })
            .collect();
        let rate = 500.0;
        let chained = chain(State::at_rest(vec![0.0, 0.0, 0.20]), &links, rate).unwrap();
        assert_eq!(chained.times_s.len(), 3 * 500 + 1);
        let steps = chained.times_s.windows(2).map(|w| w[1] - w[0]);
        assert!(steps.into_iter().all(|dt| (dt - 1.0 / rate).abs() < 1e-9));
        // No sample-to-sample jump larger than the stroke's speed allows.
        let biggest = (1..chained.times_s.len())
            .map(|k| (chained.positions.row(k) - chained.positions.row(k - 1)).amax())
            .fold(0.0, f64::max);
        assert!(biggest < 0.6 / rate, "jump {biggest} m");
        for (i, g) in goals.iter().enumerate() {
            let z = chained.positions[((i + 1) * 500, 2)];
            assert!((z - g[2]).abs() < 5e-4, "stroke {i} ends at z {z}");
        }
    }

    #[test]
    fn bad_demonstrations_and_rollouts_are_refused_with_a_reason() {
        let config = DmpConfig::default();
        let one = Demonstration::new(vec![0.0], vec![vec![0.0, 1.0]]).unwrap();
        assert_eq!(
            Dmp::fit(&[one], config).unwrap_err().to_string(),
            "demonstration 0 has 1 sample(s); a DMP needs at least 2"
        );
        let nan = Demonstration::new(
            vec![0.0, 0.1, 0.2],
            vec![vec![0.0], vec![f64::NAN], vec![1.0]],
        );
        assert_eq!(
            Dmp::fit(&[nan.unwrap()], config).unwrap_err().to_string(),
            "demonstration 0, sample 1: NaN is not a finite number"
        );
        let backwards = Demonstration::new(vec![0.0, 0.2, 0.1], vec![vec![0.0]; 3]).unwrap();
        assert!(matches!(
            Dmp::fit(&[backwards], config),
            Err(DmpError::TimeNotIncreasing { sample: 2, .. })
        ));
        let ragged = Demonstration::new(vec![0.0, 0.1], vec![vec![0.0, 0.0], vec![1.0]]);
        assert!(matches!(ragged, Err(DmpError::DimensionMismatch { .. })));
        assert_eq!(Dmp::fit(&[], config), Err(DmpError::NoDemonstration));
        let csv = "t_s,x_m\n0.0,0.0\n0.1,oops\n";
        assert_eq!(
            Demonstration::from_csv(csv).unwrap_err().to_string(),
            "line 3: NaN is not a finite number"
        );

        let dmp = Dmp::fit(&[stroke(50, 1.0, 0.0)], config).unwrap();
        let good = Rollout {
            start: State::at_rest(vec![0.0; 3]),
            goal: vec![0.0; 3],
            duration_s: 1.0,
            until_s: 1.0,
            rate_hz: 100.0,
        };
        let wrong_goal = Rollout {
            goal: vec![0.0; 2],
            ..good.clone()
        };
        assert_eq!(
            dmp.rollout(&wrong_goal).unwrap_err().to_string(),
            "the goal has 2 dimension(s); expected 3"
        );
        let no_time = Rollout {
            duration_s: 0.0,
            ..good.clone()
        };
        assert_eq!(
            dmp.rollout(&no_time).unwrap_err().to_string(),
            "the duration must be positive, not 0"
        );
        assert!(dmp.rollout(&good).is_ok());
    }
}
