use super::StudyArg;
use crate::study::{Study, bundle, size};
use indicatif::{ProgressBar, ProgressStyle};
use std::io::IsTerminal;
use std::path::PathBuf;

#[derive(Debug, clap::Args)]
pub struct TeachArgs {
    #[command(flatten)]
    pub study: StudyArg,
    /// Highest complexity (objects of each kind at most); default: the study file's k_max.
    #[arg(long = "k-max")]
    pub k_max: Option<u8>,
    /// Print the report as one JSON object instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Where to write the teaching bundle the server serves.
    #[arg(long, env = "COTEACH_BUNDLE", default_value = "./teaching.json")]
    pub bundle: PathBuf,
}

pub fn run(args: TeachArgs) -> anyhow::Result<()> {
    let study = Study::from_path(&args.study.study)?;
    let k_max = args.k_max.unwrap_or(study.k_max);
    anyhow::ensure!((1..=12).contains(&k_max), "--k-max must be between 1 and 12");
    // Reading the file refused a study too large at its k_max; a higher --k-max is held to
    // the same bounds, before anything is computed.
    let estimate = size::estimate(&study, k_max);
    estimate.check(size::Bounds::of(&study))?;
    let total = (study.configurations.len() * k_max as usize) as u64;
    let terminal = std::io::stderr().is_terminal() && !args.json;
    if !args.json
        && let Some(l) = estimate.largest()
    {
        eprintln!(
            "computing {total} teaching sets: largest game table {} states ({} at k = {}), about {} joint actions to evaluate",
            size::thousands(l.states),
            l.configuration,
            l.k,
            size::thousands(estimate.work())
        );
    }
    let bar = if terminal { ProgressBar::new(total) } else { ProgressBar::hidden() };
    bar.set_style(ProgressStyle::with_template("{bar:30} {pos}/{len} teaching sets {elapsed}").expect("valid template"));
    let started = std::time::Instant::now();
    let per_configuration = k_max as usize;
    let computed = bundle::compute(&study, k_max, |done, _| {
        bar.set_position(done as u64);
        // Without a terminal (a log, a pipe), one line per configuration instead of the bar.
        if !terminal && !args.json && done.is_multiple_of(per_configuration) {
            let name = &study.configurations[done / per_configuration - 1].name;
            eprintln!("teaching sets of {name} done ({done}/{total}, {:.1} s)", started.elapsed().as_secs_f64());
        }
    });
    bar.finish_and_clear();
    let (bundle, _) = computed?;
    let json = bundle.to_json();
    if args.json {
        print!("{json}");
    } else {
        print!("{}", table(&bundle, study.kinds.names()));
    }
    // The report is printed either way; a lossy teaching set stops here, before a bundle
    // the server would refuse is written.
    let accepted = bundle::check_teaching_loss(&study, &bundle)?;
    for loss in &accepted {
        eprintln!("warning: {loss}{}", if loss.shown { " (accepted by accept_teaching_loss = true)" } else { "" });
    }
    // A bundle for a lower k_max than the study needs would be refused by the server anyway.
    let written = k_max >= study.k_max;
    if written {
        std::fs::write(&args.bundle, &json)?;
    }
    if !args.json {
        if written {
            println!("teaching bundle written to {}", args.bundle.display());
        } else {
            println!("teaching bundle not written: --k-max {k_max} is below the study's k_max {}", study.k_max);
        }
    }
    Ok(())
}

pub fn table(b: &bundle::Bundle, kinds: &[String]) -> String {
    let mut out = format!(
        "{:<16} {:>2} {:>6} {:>9} {:>6} {:>5} {:>5} {:>5} {:>9} {:>8} {:>9} {:>7} {:>10} {:>5} {:>3}  {}\n",
        "configuration",
        "k",
        "target",
        "uncovered",
        "greedy",
        "added",
        "demos",
        "steps",
        "loss_mean",
        "loss_max",
        "game_loss",
        "slack",
        "objective",
        "exact",
        "gap",
        "contexts shown"
    );
    for c in &b.configurations {
        for l in &c.levels {
            // In the order of `kinds`, as the line under the table says, whatever the map's order.
            let count = |d: &bundle::DemonstrationJson, k: &String| d.counts.get(k).map_or_else(|| "?".into(), |v| v.to_string());
            let shown: Vec<String> = l.demonstrations.iter().map(|d| format!("({})", kinds.iter().map(|k| count(d, k)).collect::<Vec<_>>().join(","))).collect();
            out += &format!(
                "{:<16} {:>2} {:>6} {:>9} {:>6} {:>5} {:>5} {:>5} {:>9.4} {:>8.4} {:>9.4} {:>7.3} {:>10.4} {:>5} {:>3}  {}\n",
                c.name,
                l.k,
                l.target,
                l.uncovered,
                l.greedy,
                l.added,
                l.demonstrations.len(),
                l.demonstrated_steps,
                l.loss_mean,
                l.loss_max,
                l.game_loss_max,
                l.learner_slack,
                l.learner_objective,
                l.exact_minimum.map(|e| e.to_string()).unwrap_or_else(|| "-".into()),
                // The greedy cover's excess over the exact minimum cover.
                l.exact_minimum.map(|e| (l.greedy - e).to_string()).unwrap_or_else(|| "-".into()),
                shown.join(" ")
            );
        }
    }
    out += &format!("contexts as counts of ({}); gap = greedy - exact minimum cover\n", kinds.join(", "));
    out
}
