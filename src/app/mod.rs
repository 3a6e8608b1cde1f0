//! The study's use cases: enrolment, teaching, games, questions, completion and the
//! experimenter's summary, results and exclusions. Each takes the study's context and a
//! participant (or a code) and returns a wire type of `api` or a refusal; HTTP handlers
//! and HTML pages both call them, so a page and the JSON API cannot drift apart.

pub mod admin;
pub mod body;
pub mod checks;
pub mod enrolment;
pub mod exclusions;
pub mod figures;
pub mod flow;
pub mod games;
pub mod live;
pub mod monitor;
pub mod practice;
pub mod questions;
pub mod sessions;
pub mod teaching;
pub mod tokens;

use crate::game::{PolicyTable, Solver, TIE_TOLERANCE};
use crate::store::{ParticipantRow, Store, StoreError};
use crate::study::bundle::{Bundle, DemonstrationJson};
use crate::study::plan::TeachingMethod;
use crate::study::random_draw::DemonstrationPool;
use crate::study::{Configuration, Position, Stage, Study, balanced_latin_square, random_draw};
use std::borrow::Cow;
use std::collections::HashMap;

/// What a round shows a participant, by the condition's teaching method.
#[derive(Debug, Clone, PartialEq)]
pub struct RoundTeaching<'a> {
    /// The demonstrations (the SCOT set, or the random draw) and the complexity they come from.
    pub demonstrations: Option<(u8, Cow<'a, [DemonstrationJson]>)>,
    /// The score sheet is shown (at the teaching and beside the game).
    pub sheet: bool,
    /// The random control's draw: the round's seed and the drawn contexts.
    pub draw: Option<(i64, Vec<&'a crate::game::Context>)>,
}

impl RoundTeaching<'_> {
    pub fn shown(&self) -> &[DemonstrationJson] {
        self.demonstrations.as_ref().map_or(&[], |(_, d)| d)
    }
}

/// A study version as served: its study, its teaching, the robot of each configuration,
/// its Latin square and its random draws' pools. A participant is served under the version
/// they enrolled in until they finish, even after the server moves to a newer one.
pub struct StudyVersion {
    /// Its fingerprint (`study::version`).
    pub version: String,
    pub study: Study,
    pub bundle: Bundle,
    /// `pi*` of each configuration (and the practice) over its game context: the robot.
    pub robots: HashMap<String, PolicyTable>,
    pub latin_square: Vec<Vec<usize>>,
    /// Per configuration and complexity a random condition draws from: its pool.
    pub pools: HashMap<(String, u8), DemonstrationPool>,
}

impl StudyVersion {
    pub fn new(study: Study, bundle: Bundle) -> Self {
        let robots = std::iter::once(&study.practice)
            .chain(&study.configurations)
            .map(|c| (c.name.clone(), Solver::covering([&c.game]).solve(&c.weights, study.gamma, TIE_TOLERANCE)))
            .collect();
        let latin_square = balanced_latin_square(study.configurations.len());
        let version = crate::study::version::version(&study, &bundle).0;
        let pools = random_draw::pools(&study);
        StudyVersion { version, study, bundle, robots, latin_square, pools }
    }

    /// The configuration a participant plays in round `round`.
    pub fn round_configuration(&self, p: &ParticipantRow, round: i64) -> AppResult<&Configuration> {
        let names = p.rounds();
        let name = usize::try_from(round)
            .ok()
            .and_then(|r| names.get(r))
            .ok_or_else(|| AppError::not_found(format!("there is no round {round}; rounds are 0 to {}", names.len().saturating_sub(1))))?;
        self.study.configuration(name).ok_or_else(|| AppError::internal("round configuration", format!("configuration {name} missing from study")))
    }

    /// What the participant's condition shows in round `round` (of configuration `cfg`).
    pub fn round_teaching(&self, p: &ParticipantRow, round: i64, cfg: &Configuration) -> RoundTeaching<'_> {
        let method = self.study.condition(&p.condition).map_or(TeachingMethod::ScoreSheet, |c| c.method);
        let scot = |k: u8| self.bundle.level(&cfg.name, k);
        let (demonstrations, draw) = match method {
            TeachingMethod::Demonstrations { complexity: k } | TeachingMethod::DemonstrationsAndSheet { complexity: k } => {
                (scot(k).map(|l| (k, Cow::Borrowed(l.demonstrations.as_slice()))), None)
            }
            TeachingMethod::Random { complexity: k } => match self.pools.get(&(cfg.name.clone(), k)) {
                Some(pool) => {
                    // As many as the machine-taught set of the same complexity shows.
                    let count = scot(k).map_or(0, |l| l.demonstrations.len());
                    let seed = random_draw::round_seed(p.option_seed, round.max(0) as usize);
                    let picked = random_draw::draw(&pool.contexts, count, seed);
                    let shown = picked.iter().map(|&i| pool.demonstrations[i].clone()).collect();
                    (Some((k, Cow::Owned(shown))), Some((seed, picked.iter().map(|&i| &pool.contexts[i]).collect())))
                }
                None => (None, None),
            },
            TeachingMethod::ScoreSheet | TeachingMethod::None => (None, None),
        };
        RoundTeaching { demonstrations, sheet: method.shows_sheet(), draw }
    }
}

/// What the use cases work with, built once at start-up.
pub struct Context {
    /// The version served to new participants, and shown by the dashboard, analysis and
    /// exports unless asked otherwise.
    pub current: StudyVersion,
    /// Older versions kept with their study file and bundle, whose participants are still
    /// taking part: each is served under their own until they finish.
    pub older: HashMap<String, StudyVersion>,
    pub store: Store,
    /// Drives assignment ties and option orders: seeded for reproducible pilots and bots,
    /// from the OS otherwise. Tokens never come from it.
    pub study_rng: std::sync::Mutex<rand_chacha::ChaCha8Rng>,
    /// The dashboard's and analysis page's figures, refreshed at most every few seconds.
    pub figures: figures::FigureCache,
    /// The games being played, as of their last committed turn.
    pub live: live::LiveGames,
}

// New participants, the experimenter's pages and the server's own checks read the current
// version as the context's own; a participant's requests go through `Context::of`.
impl std::ops::Deref for Context {
    type Target = StudyVersion;
    fn deref(&self) -> &StudyVersion {
        &self.current
    }
}

impl Context {
    pub fn new(study: Study, bundle: Bundle, store: Store, seed: Option<u64>) -> Self {
        use rand_chacha::rand_core::SeedableRng;
        let study_rng = std::sync::Mutex::new(match seed {
            Some(s) => rand_chacha::ChaCha8Rng::seed_from_u64(s),
            None => rand_chacha::ChaCha8Rng::from_os_rng(),
        });
        Context { current: StudyVersion::new(study, bundle), older: HashMap::new(), store, study_rng, figures: figures::FigureCache::default(), live: live::LiveGames::default() }
    }

    /// Serves the participants of these older versions under their own.
    pub fn with_older(mut self, older: impl IntoIterator<Item = StudyVersion>) -> Self {
        self.older.extend(older.into_iter().filter(|v| v.version != self.current.version).map(|v| (v.version.clone(), v)));
        self
    }

    /// The version a participant is served under: the one they enrolled in when it is kept,
    /// else the current one (participants of versions served before versions were kept).
    pub fn of(&self, p: &ParticipantRow) -> &StudyVersion {
        p.study_version.as_deref().and_then(|v| self.older.get(v)).unwrap_or(&self.current)
    }

    /// The configuration a participant plays in round `round`, in their version.
    pub fn round_configuration(&self, p: &ParticipantRow, round: i64) -> AppResult<&Configuration> {
        self.of(p).round_configuration(p, round)
    }

    /// What the participant's condition shows in round `round`, in their version.
    pub fn round_teaching(&self, p: &ParticipantRow, round: i64, cfg: &Configuration) -> RoundTeaching<'_> {
        self.of(p).round_teaching(p, round, cfg)
    }
}

/// Why a use case refused, in the study's terms; the web turns it into a status and code.
#[derive(Debug, thiserror::Error)]
pub enum AppError {
    /// The request is for another step than the participant's current one.
    #[error("{0}")]
    WrongStage(String),
    /// A demonstration reported watched sooner than it can be played at a normal speed.
    #[error("{0}")]
    TooFast(String),
    /// A demonstration reported watched without a recorded play of it from its first step
    /// to its last (or a play's end without its start).
    #[error("{0}")]
    NotWatched(String),
    /// A turn number that is neither the next turn nor the last one played.
    #[error("{0}")]
    WrongTurn(String),
    /// An attempt of the comprehension check that is neither the next one nor the last one
    /// sent again with the same answers.
    #[error("{0}")]
    WrongAttempt(String),
    /// A platform id that took part already, sent by someone who does not prove to be its
    /// participant (neither its platform session nor its token).
    #[error("{0}")]
    AlreadyTakenPart(String),
    /// The request's content is not an allowed answer; `field` names the study file's
    /// question (a demographic) it is about, when it is about one.
    #[error("{message}")]
    Invalid { code: &'static str, message: String, field: Option<String> },
    /// A body that is not JSON at all.
    #[error("{0}")]
    NotJson(String),
    #[error("{0}")]
    NotFound(String),
    /// No participant holds the token.
    #[error("unknown participant token")]
    UnknownParticipant,
    #[error(transparent)]
    Store(#[from] StoreError),
    /// A bug or broken data; logged where it is made, answered without its cause.
    #[error("internal error")]
    Internal,
}

pub type AppResult<T> = Result<T, AppError>;

impl AppError {
    pub fn wrong_stage(message: impl Into<String>) -> Self {
        AppError::WrongStage(message.into())
    }
    pub fn wrong_turn(message: impl Into<String>) -> Self {
        AppError::WrongTurn(message.into())
    }
    pub fn invalid(code: &'static str, message: impl Into<String>) -> Self {
        AppError::Invalid { code, message: message.into(), field: None }
    }
    pub fn not_found(message: impl Into<String>) -> Self {
        AppError::NotFound(message.into())
    }
    pub fn internal(context: &str, err: impl std::fmt::Display) -> Self {
        tracing::error!(%err, "internal error: {context}");
        AppError::Internal
    }
}

pub fn position(p: &ParticipantRow) -> Position {
    Position { stage: p.stage, round: p.round.max(0) as u32 }
}

/// A request for a step other than the current one is refused before its body is read.
pub fn require_stage(p: &ParticipantRow, stage: Stage, round: Option<i64>) -> AppResult<()> {
    let here = position(p);
    let round_ok = round.is_none_or(|r| r == here.round as i64);
    if here.stage == stage && round_ok {
        return Ok(());
    }
    let at = if here.stage.has_round() { format!("{} of round {}", here.stage.as_str(), here.round) } else { here.stage.as_str().to_string() };
    let want = match round {
        Some(r) => format!("{} of round {r}", stage.as_str()),
        None => stage.as_str().to_string(),
    };
    Err(AppError::wrong_stage(format!("this is the {want} step, but the participant is at {at}")))
}
