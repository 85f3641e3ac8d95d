use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// The paper's human hardness classes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "lowercase")]
pub enum Hardness {
    /// Carrot, raw apple, potato, celery.
    Hard,
    /// Cheese, cucumber, pepper, …
    Medium,
    /// Banana, bread, tomato, boiled vegetables, …
    Soft,
}

/// The paper's human juiciness classes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "lowercase")]
pub enum Juiciness {
    /// Tomato, orange, cucumber, …
    Juicy,
    /// Carrot, potato, mozzarella, …
    Medium,
    /// Bread, cheddar, banana, …
    Dry,
}

impl Hardness {
    /// The label as written in recordings and tables: `hard`, `medium`, `soft`.
    pub fn label(self) -> &'static str {
        match self {
            Hardness::Hard => "hard",
            Hardness::Medium => "medium",
            Hardness::Soft => "soft",
        }
    }
}

impl Juiciness {
    /// The label as written in recordings and tables: `juicy`, `medium`, `dry`.
    pub fn label(self) -> &'static str {
        match self {
            Juiciness::Juicy => "juicy",
            Juiciness::Medium => "medium",
            Juiciness::Dry => "dry",
        }
    }
}

/// The actions of a trial, in the order the conductor runs them (which is
/// also their sort order): a cutting trial's capture, cut, capture, or a
/// playing trial's capture, push, reset, grasp, release, capture.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize, JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum Action {
    /// Overhead RGB-D capture before the interaction.
    CaptureBefore,
    /// Cut the slice off: the knife's slicing strokes, chained until the
    /// blade reaches the board, the tongs holding the food.
    Cut,
    /// Push down on the slice until 10 N.
    Push,
    /// Return to the pre-grasp pose.
    Reset,
    /// Grasp the slice until 60 N.
    Grasp,
    /// Lift to 15 cm and release: the slice drops on the board.
    Release,
    /// Overhead RGB-D capture after the interaction.
    CaptureAfter,
}

impl Action {
    /// Every action of a cutting trial, in protocol order.
    pub const CUTTING: [Action; 3] = [Action::CaptureBefore, Action::Cut, Action::CaptureAfter];

    /// Every action of a playing trial, in protocol order.
    pub const PROTOCOL: [Action; 6] = [
        Action::CaptureBefore,
        Action::Push,
        Action::Reset,
        Action::Grasp,
        Action::Release,
        Action::CaptureAfter,
    ];
}

/// What a trial does to its slice.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum TrialKind {
    /// Push, grasp and drop the slice ([`Action::PROTOCOL`]).
    #[default]
    Play,
    /// Cut the slice off the food ([`Action::CUTTING`]).
    Cut,
}

impl TrialKind {
    /// The actions of a trial of this kind, in protocol order.
    pub fn actions(self) -> &'static [Action] {
        match self {
            TrialKind::Play => &Action::PROTOCOL,
            TrialKind::Cut => &Action::CUTTING,
        }
    }
}

/// One trial: which slice of which food, and the human labels it carries.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Trial {
    /// Stable id, `<food>[-boiled]/s<slice>/t<trial>` for a playing trial
    /// (e.g. `apple/s03/t1`), `<food>[-boiled]/s<slice>/cut` for the cut
    /// that made the slice.
    pub id: String,
    /// Playing or cutting; recordings from before cutting trials are playing.
    #[serde(default)]
    pub kind: TrialKind,
    /// For a playing trial of a slice this run cut: the cutting trial's id.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cut_trial: Option<String>,
    /// Food name as in the catalog, e.g. `bell pepper`.
    pub food: String,
    /// Boiled for 10 minutes before slicing.
    pub cooked: bool,
    /// Slice type, 1–14 (see the catalog's slice table).
    pub slice_type: u8,
    /// Trial number within the slice, from 0.
    pub trial: u32,
    /// Hardness label.
    pub hardness: Hardness,
    /// Juiciness label.
    pub juiciness: Juiciness,
    /// Slice thickness, mm.
    pub thickness_mm: f64,
    /// Cut angle from vertical, degrees.
    pub angle_deg: f64,
    /// Cut between the tongs (in-hand) rather than on the board.
    pub in_hand: bool,
}

/// What an [`Event`] marks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum EventKind {
    /// The conductor starts a run of trials.
    RunStart,
    /// The run is over; nothing more follows.
    RunEnd,
    /// A trial begins.
    TrialStart,
    /// A trial ends.
    TrialEnd,
    /// An action begins.
    ActionStart,
    /// An action ends.
    ActionEnd,
}

/// A conductor event on `pwf/<rig>/events`. Action events bracket each
/// action in capture time, and trial events bracket its actions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Event {
    /// What this event marks.
    pub kind: EventKind,
    /// The trial, for every event but run start and end.
    pub trial: Option<Trial>,
    /// The action, for action events.
    pub action: Option<Action>,
    /// Free text: why an action failed, the run's parameters, …
    pub detail: Option<String>,
}

impl Event {
    /// The event that opens a run.
    pub fn run_start() -> Self {
        Self {
            kind: EventKind::RunStart,
            trial: None,
            action: None,
            detail: None,
        }
    }
}
