//! HTTP integration tests: a real server on port 0 with a fresh database file per test.

mod common;
mod errors;
mod flow;
mod restart;
mod admin;
mod pages;
mod simulate;
mod hostile;
mod reliability;
mod teaching_loss;
mod analysis;
mod scripts;
mod twice;
mod oneshot;
mod versions;
mod migration;
mod exports;
mod monitor;
mod front;
mod harden;
mod group_commit;
mod bench;
