//! A typed client of the participant API over the wire types beside it: every path, method
//! and body of SPEC section 4 is spelled here once, in [`Call`]. `simulate`'s bots, `bench
//! load` and the HTTP tests talk to the server through it.
//!
//! The client sends well-formed calls. [`Client::send`] gives the answer's status and body
//! whatever they are, and [`Client::request`] the request itself (for headers of the
//! caller's, or to read the answer's); requests that are malformed on purpose are built by
//! the caller.

use super::{
    Completion, ComprehensionAnswers, ComprehensionCheck, ComprehensionResult, Enrolled, Enrolment, ErrorBody, GameState, Health, Me, PlayEvent, StrategyChoice, StrategyQuestion,
    Survey, SurveyAnswers, TeachingMaterial, TurnAnswer, TurnRequest, Viewed,
};
use bytes::Bytes;
use reqwest::{Method, StatusCode};
use serde::de::DeserializeOwned;
use serde_json::Value;
use std::fmt::Write as _;
use std::time::Duration;

/// Which game of the participant's: the practice, or a round's (numbered from 0).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Game {
    Practice,
    Round(usize),
}

/// One call of the participant API, with its body.
#[derive(Debug, Clone, Copy)]
pub enum Call<'a> {
    /// `GET /healthz`.
    Health,
    /// `POST /api/v1/participants`: no token needed.
    Enrol(&'a Enrolment),
    Me,
    Teaching(usize),
    Viewed(usize, &'a Viewed),
    Play(usize, &'a PlayEvent),
    /// `POST .../game`: starts the game (again: the same game while it runs).
    StartGame(Game),
    /// `GET .../game`.
    Game(Game),
    Turn(Game, &'a TurnRequest),
    Strategy(usize),
    ChooseStrategy(usize, &'a StrategyChoice),
    /// `GET /api/v1/checks/comprehension`.
    Comprehension,
    AnswerComprehension(&'a ComprehensionAnswers),
    Survey,
    AnswerSurvey(&'a SurveyAnswers),
    Complete,
}

impl Call<'_> {
    pub fn method(&self) -> Method {
        match self {
            Call::Health | Call::Me | Call::Teaching(_) | Call::Game(_) | Call::Strategy(_) | Call::Comprehension | Call::Survey => Method::GET,
            _ => Method::POST,
        }
    }

    /// Appends the call's path to `out` (the server's address comes before it).
    pub fn write_path(&self, out: &mut String) {
        let game = |out: &mut String, g: &Game| {
            let _ = match g {
                Game::Practice => write!(out, "/api/v1/practice/game"),
                Game::Round(i) => write!(out, "/api/v1/rounds/{i}/game"),
            };
        };
        let _ = match self {
            Call::Health => write!(out, "/healthz"),
            Call::Enrol(_) => write!(out, "/api/v1/participants"),
            Call::Me => write!(out, "/api/v1/me"),
            Call::Teaching(i) => write!(out, "/api/v1/rounds/{i}/teaching"),
            Call::Viewed(i, _) => write!(out, "/api/v1/rounds/{i}/teaching/viewed"),
            Call::Play(i, _) => write!(out, "/api/v1/rounds/{i}/teaching/plays"),
            Call::StartGame(g) | Call::Game(g) => {
                game(out, g);
                Ok(())
            }
            Call::Turn(g, _) => {
                game(out, g);
                write!(out, "/turns")
            }
            Call::Strategy(i) | Call::ChooseStrategy(i, _) => write!(out, "/api/v1/rounds/{i}/strategy"),
            Call::Comprehension | Call::AnswerComprehension(_) => write!(out, "/api/v1/checks/comprehension"),
            Call::Survey | Call::AnswerSurvey(_) => write!(out, "/api/v1/survey"),
            Call::Complete => write!(out, "/api/v1/complete"),
        };
    }

    pub fn path(&self) -> String {
        let mut p = String::new();
        self.write_path(&mut p);
        p
    }

    /// Whether `status` is this call's success: 201 for a new participant (200 when an
    /// enrolment finds the one it names), 204 for what answers nothing, else 200.
    pub fn succeeded(&self, status: StatusCode) -> bool {
        match self {
            Call::Enrol(_) => status == StatusCode::CREATED || status == StatusCode::OK,
            Call::Viewed(..) | Call::Play(..) | Call::ChooseStrategy(..) | Call::AnswerSurvey(_) => status == StatusCode::NO_CONTENT,
            _ => status == StatusCode::OK,
        }
    }

    fn describe(&self) -> String {
        format!("{} {}", self.method(), self.path())
    }
}

/// What went wrong with a call.
#[derive(Debug, thiserror::Error)]
pub enum ClientError {
    #[error("{call}: {source}")]
    Http {
        call: String,
        #[source]
        source: reqwest::Error,
    },
    /// The server answered, but not with the call's success.
    #[error("{call} answered {status}: {body}")]
    Refused { call: String, status: StatusCode, body: String },
    #[error("{call}: unexpected answer ({source}): {body}")]
    Decode {
        call: String,
        body: String,
        #[source]
        source: serde_json::Error,
    },
}

impl ClientError {
    /// The status of a refusal.
    pub fn status(&self) -> Option<StatusCode> {
        match self {
            ClientError::Refused { status, .. } => Some(*status),
            _ => None,
        }
    }

    /// The error code of a refusal (`{"error": {"code"}}`).
    pub fn code(&self) -> Option<String> {
        match self {
            ClientError::Refused { body, .. } => serde_json::from_str::<ErrorBody>(body).ok().map(|e| e.error.code),
            _ => None,
        }
    }
}

/// A server's answer to a call: its status and body, read whole.
#[derive(Debug, Clone)]
pub struct Answer {
    pub status: StatusCode,
    pub body: Bytes,
}

impl Answer {
    /// The body as the call's answer `T` when the status is the call's success (an empty
    /// body reads as `null`, so `()` takes a 204), else the refusal.
    pub fn decode<T: DeserializeOwned>(&self, call: &Call<'_>) -> Result<T, ClientError> {
        if !call.succeeded(self.status) {
            return Err(ClientError::Refused { call: call.describe(), status: self.status, body: String::from_utf8_lossy(&self.body).into_owned() });
        }
        let body: &[u8] = if self.body.is_empty() { b"null" } else { &self.body };
        serde_json::from_slice(body).map_err(|source| ClientError::Decode { call: call.describe(), body: String::from_utf8_lossy(&self.body).into_owned(), source })
    }

    /// The body as JSON: `null` when empty, a string when it is not JSON.
    pub fn json(&self) -> Value {
        if self.body.is_empty() {
            return Value::Null;
        }
        serde_json::from_slice(&self.body).unwrap_or_else(|_| Value::String(String::from_utf8_lossy(&self.body).into_owned()))
    }
}

/// The participant API of one server, as one participant (the token) or as nobody yet.
#[derive(Debug, Clone)]
pub struct Client {
    http: reqwest::Client,
    base: String,
    token: Option<String>,
    retry: bool,
}

/// Attempts of a retrying client, and its first and longest pauses.
const ATTEMPTS: usize = 8;
const FIRST_PAUSE: Duration = Duration::from_millis(250);
const LONGEST_PAUSE: Duration = Duration::from_secs(32);

impl Client {
    /// A client of the server at `base` (`http://host:port`), over `http` (whose pool and
    /// timeouts the caller chooses).
    pub fn new(http: reqwest::Client, base: &str) -> Client {
        Client { http, base: base.trim_end_matches('/').to_string(), token: None, retry: false }
    }

    /// The same server as the participant of `token`.
    pub fn with_token(&self, token: &str) -> Client {
        Client { token: Some(token.to_string()), ..self.clone() }
    }

    pub fn set_token(&mut self, token: Option<String>) {
        self.token = token;
    }

    pub fn token(&self) -> Option<&str> {
        self.token.as_deref()
    }

    pub fn base(&self) -> &str {
        &self.base
    }

    /// Tries a refused connection or a 429 or 503 answer again, with backoff (up to 8
    /// attempts): those change nothing on the server, so a call is never applied twice.
    pub fn retrying(self) -> Client {
        Client { retry: true, ..self }
    }

    pub fn url(&self, call: &Call<'_>) -> String {
        let mut url = String::with_capacity(self.base.len() + 48);
        url.push_str(&self.base);
        call.write_path(&mut url);
        url
    }

    /// The request of a call, with the token and the JSON body, not sent.
    pub fn request(&self, call: Call<'_>) -> reqwest::RequestBuilder {
        let mut rb = self.http.request(call.method(), self.url(&call));
        if let Some(t) = &self.token {
            rb = rb.bearer_auth(t);
        }
        match call {
            Call::Enrol(b) => rb.json(b),
            Call::Viewed(_, b) => rb.json(b),
            Call::Play(_, b) => rb.json(b),
            Call::Turn(_, b) => rb.json(b),
            Call::ChooseStrategy(_, b) => rb.json(b),
            Call::AnswerSurvey(b) => rb.json(b),
            Call::AnswerComprehension(b) => rb.json(b),
            _ => rb,
        }
    }

    /// Sends a call and reads its answer, whatever the status.
    pub async fn send(&self, call: Call<'_>) -> Result<Answer, ClientError> {
        let http = |source| ClientError::Http { call: call.describe(), source };
        let mut pause = FIRST_PAUSE;
        for attempt in 1..=ATTEMPTS {
            let again = self.retry && attempt < ATTEMPTS;
            match self.request(call).send().await {
                Ok(r) if again && (r.status() == StatusCode::TOO_MANY_REQUESTS || r.status() == StatusCode::SERVICE_UNAVAILABLE) => {}
                Ok(r) => {
                    let status = r.status();
                    return Ok(Answer { status, body: r.bytes().await.map_err(http)? });
                }
                Err(e) if again && e.is_connect() => {}
                Err(e) => return Err(http(e)),
            }
            tokio::time::sleep(pause).await;
            pause = (pause * 2).min(LONGEST_PAUSE);
        }
        unreachable!("the last attempt returns")
    }

    /// Sends a call and reads its answer as `T`; a refusal is an error.
    pub async fn call<T: DeserializeOwned>(&self, call: Call<'_>) -> Result<T, ClientError> {
        self.send(call).await?.decode(&call)
    }

    pub async fn health(&self) -> Result<Health, ClientError> {
        self.call(Call::Health).await
    }
    pub async fn enrol(&self, enrolment: &Enrolment) -> Result<Enrolled, ClientError> {
        self.call(Call::Enrol(enrolment)).await
    }
    pub async fn me(&self) -> Result<Me, ClientError> {
        self.call(Call::Me).await
    }
    pub async fn teaching(&self, round: usize) -> Result<TeachingMaterial, ClientError> {
        self.call(Call::Teaching(round)).await
    }
    pub async fn viewed(&self, round: usize, viewed: &Viewed) -> Result<(), ClientError> {
        self.call(Call::Viewed(round, viewed)).await
    }
    pub async fn play_event(&self, round: usize, event: &PlayEvent) -> Result<(), ClientError> {
        self.call(Call::Play(round, event)).await
    }
    pub async fn start_game(&self, game: Game) -> Result<GameState, ClientError> {
        self.call(Call::StartGame(game)).await
    }
    pub async fn game(&self, game: Game) -> Result<GameState, ClientError> {
        self.call(Call::Game(game)).await
    }
    pub async fn turn(&self, game: Game, turn: &TurnRequest) -> Result<TurnAnswer, ClientError> {
        self.call(Call::Turn(game, turn)).await
    }
    pub async fn strategy(&self, round: usize) -> Result<StrategyQuestion, ClientError> {
        self.call(Call::Strategy(round)).await
    }
    pub async fn choose_strategy(&self, round: usize, choice: &StrategyChoice) -> Result<(), ClientError> {
        self.call(Call::ChooseStrategy(round, choice)).await
    }
    pub async fn comprehension(&self) -> Result<ComprehensionCheck, ClientError> {
        self.call(Call::Comprehension).await
    }
    pub async fn answer_comprehension(&self, answers: &ComprehensionAnswers) -> Result<ComprehensionResult, ClientError> {
        self.call(Call::AnswerComprehension(answers)).await
    }
    pub async fn survey(&self) -> Result<Survey, ClientError> {
        self.call(Call::Survey).await
    }
    pub async fn answer_survey(&self, answers: &SurveyAnswers) -> Result<(), ClientError> {
        self.call(Call::AnswerSurvey(answers)).await
    }
    pub async fn complete(&self) -> Result<Completion, ClientError> {
        self.call(Call::Complete).await
    }
}

/// A play of a demonstration of `steps` steps from its first step to its last at normal
/// speed, as its start and end events: what simulated participants, the benchmark's bots and
/// the tests send before `viewed`. The end reports the play's time by the player's clock at
/// 1x (`watched_ms`): bots are timed by it, not by the server's clock.
pub fn whole_play(demonstration: i64, steps: usize) -> (super::PlayEvent, super::PlayEvent) {
    use super::{PlayEvent, PlayEventKind};
    let ms = steps as i64 * (crate::app::teaching::PLAYER_STEP_MS + crate::app::teaching::PLAYER_GAP_MS);
    (
        PlayEvent { demonstration, event: PlayEventKind::Start, speed: Some(1.0), watched_ms: None, reached_end: None },
        PlayEvent { demonstration, event: PlayEventKind::End, speed: Some(1.0), watched_ms: Some(ms), reached_end: Some(true) },
    )
}

impl Client {
    /// Watches demonstration `demonstration` (of `steps` steps) of a round: its whole play
    /// (`whole_play`), then `viewed`.
    pub async fn watch(&self, round: usize, demonstration: i64, steps: usize) -> Result<(), ClientError> {
        let (start, end) = whole_play(demonstration, steps);
        self.play_event(round, &start).await?;
        self.play_event(round, &end).await?;
        self.viewed(round, &Viewed { demonstration, watched_ms: None, speed: None }).await
    }
}

/// The right answers to an attempt of the comprehension check, from the study's plan: what
/// simulated participants, the benchmark's bots and the tests answer, who know the rules.
pub fn right_answers(check: &ComprehensionCheck, plan: &crate::study::plan::Comprehension) -> ComprehensionAnswers {
    let answers = check.items.iter().filter_map(|q| plan.items.iter().find(|i| i.id == q.id).map(|i| (q.id.clone(), i.correct as u32))).collect();
    ComprehensionAnswers { attempt: check.attempt, answers }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_call_has_the_servers_path_and_method() {
        let (e, v, p, t, c, a) = (
            Enrolment::default(),
            Viewed { demonstration: 0, watched_ms: None, speed: None },
            PlayEvent { demonstration: 0, event: super::super::PlayEventKind::Start, speed: None, watched_ms: None, reached_end: None },
            TurnRequest { turn: 0, action: "none".into(), decision_ms: None },
            StrategyChoice { choice: "x".into() },
            SurveyAnswers { answers: Default::default() },
        );
        let calls = [
            (Call::Health, "GET", "/healthz"),
            (Call::Enrol(&e), "POST", "/api/v1/participants"),
            (Call::Me, "GET", "/api/v1/me"),
            (Call::Teaching(2), "GET", "/api/v1/rounds/2/teaching"),
            (Call::Viewed(2, &v), "POST", "/api/v1/rounds/2/teaching/viewed"),
            (Call::Play(2, &p), "POST", "/api/v1/rounds/2/teaching/plays"),
            (Call::StartGame(Game::Practice), "POST", "/api/v1/practice/game"),
            (Call::Game(Game::Round(1)), "GET", "/api/v1/rounds/1/game"),
            (Call::Turn(Game::Practice, &t), "POST", "/api/v1/practice/game/turns"),
            (Call::Turn(Game::Round(3), &t), "POST", "/api/v1/rounds/3/game/turns"),
            (Call::Strategy(0), "GET", "/api/v1/rounds/0/strategy"),
            (Call::ChooseStrategy(0, &c), "POST", "/api/v1/rounds/0/strategy"),
            (Call::Survey, "GET", "/api/v1/survey"),
            (Call::AnswerSurvey(&a), "POST", "/api/v1/survey"),
            (Call::Complete, "POST", "/api/v1/complete"),
        ];
        for (call, method, path) in calls {
            assert_eq!((call.method().as_str(), call.path().as_str()), (method, path));
        }
        let client = Client::new(reqwest::Client::new(), "http://127.0.0.1:1/");
        assert_eq!(client.url(&Call::Me), "http://127.0.0.1:1/api/v1/me");
    }

    #[test]
    fn an_answer_is_the_calls_only_with_its_success_status() {
        let ok = Answer { status: StatusCode::NO_CONTENT, body: Bytes::new() };
        let c = StrategyChoice { choice: "x".into() };
        ok.decode::<()>(&Call::ChooseStrategy(0, &c)).unwrap();
        let refused = Answer { status: StatusCode::CONFLICT, body: Bytes::from_static(br#"{"error":{"code":"wrong_stage","message":"m"}}"#) };
        let e = refused.decode::<Me>(&Call::Me).unwrap_err();
        assert_eq!((e.status(), e.code().as_deref()), (Some(StatusCode::CONFLICT), Some("wrong_stage")));
        assert_eq!(refused.json()["error"]["code"], "wrong_stage");
        assert!(Answer { status: StatusCode::OK, body: Bytes::from_static(b"{}") }.decode::<Me>(&Call::Me).is_err(), "a body that is no Me");
    }
}
