use clap::Parser;

fn main() -> std::process::ExitCode {
    let cli = coteach::cli::Cli::parse();
    match coteach::cli::run(cli) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
