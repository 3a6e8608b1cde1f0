//! coteach: a study server for human-robot machine-teaching studies.
//!
//! `game` and `teaching` are pure computation; `study` holds the study file and the plain
//! study logic; `store` is the only place with SQL; `web` turns HTTP into calls of these.

pub mod game;
pub mod teaching;
pub mod study;
pub mod cli;
