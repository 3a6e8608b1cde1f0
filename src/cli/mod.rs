//! The `coteach` command line: one binary, one subcommand per job.

pub mod bench;
pub mod delete;
pub mod export;
pub mod preregister;
pub mod serve;
pub mod simulate;
pub mod teach;

use clap::{Parser, Subcommand};
use std::path::PathBuf;

#[derive(Debug, Parser)]
#[command(name = "coteach", version, about = "Study server for human-robot machine-teaching studies")]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

// Parsed once per process and matched at once: a boxed variant would save nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Compute every teaching set of the study, print the table and write the teaching bundle.
    Teach(teach::TeachArgs),
    /// Run the study server.
    Serve(serve::ServeArgs),
    /// Run simulated participants through the real HTTP API and predict the study's results.
    Simulate(simulate::SimulateArgs),
    /// Print the benchmark figures of docs/benchmarks.md.
    Bench(bench::BenchArgs),
    /// Write the CSV exports, the codebook and a zip from the database file.
    Export(export::ExportArgs),
    /// Copy a consistent snapshot of the database, also while the server runs.
    Backup(export::BackupArgs),
    /// Delete a participant's data on their request (withdrawal); the audit log keeps a line.
    Delete(delete::DeleteArgs),
    /// Write the study's pre-registration (Markdown and HTML) from the study file and record it.
    Preregister(preregister::PreregisterArgs),
}

/// The study file flag shared by every subcommand.
#[derive(Debug, Clone, clap::Args)]
pub struct StudyArg {
    /// The study file.
    #[arg(long = "study", env = "COTEACH_STUDY", default_value = "./study.toml")]
    pub study: PathBuf,
}

pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Teach(a) => teach::run(a),
        Command::Serve(a) => serve::run(a),
        Command::Simulate(a) => simulate::run(a),
        Command::Bench(a) => bench::run(a),
        Command::Export(a) => export::export(a),
        Command::Backup(a) => export::backup(a),
        Command::Delete(a) => delete::delete(a),
        Command::Preregister(a) => preregister::run(a),
    }
}
