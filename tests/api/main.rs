//! HTTP integration tests: a real server on port 0 with a fresh database file per test.

mod admin;
mod analysis;
mod attacks;
mod bench;
mod checks;
mod common;
mod dashboard;
mod errors;
mod exclusion_rules;
mod exports;
mod flow;
mod front;
mod group_commit;
mod harden;
mod hostile;
mod migration;
mod monitor;
mod oneshot;
mod pages;
mod reliability;
mod restart;
mod scripts;
mod simulate;
mod teaching_loss;
mod twice;
mod versions;
