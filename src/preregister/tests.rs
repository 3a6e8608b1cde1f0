use super::*;
use crate::study::version;

const SHIPPED: &str = include_str!("../../study.toml");
const POWER: &str = include_str!("../../tests/fixtures/power_shipped.json");

/// The shipped study, its bundle and fingerprint, and the fixture power file made for it
/// (its version filled in with the study's, so that the fixture lasts edits of the study
/// file that change the fingerprint).
fn shipped(edit: impl Fn(String) -> String) -> (Study, Bundle, String, PowerFile) {
    let study = Study::parse(&edit(SHIPPED.to_string())).unwrap();
    let (bundle, _) = crate::study::bundle::compute(&study, study.k_max, |_, _| {}).unwrap();
    let (fingerprint, _) = version::version(&study, &bundle);
    let mut power = PowerFile::parse(POWER).unwrap();
    power.study_version = fingerprint.clone();
    (study, bundle, fingerprint, power)
}

fn write_with(study: &Study, bundle: &Bundle, fingerprint: &str, collected: &Collected, power: Option<&PowerFile>) -> Result<Document, Refusal> {
    let scripts = script_hashes();
    write(&Inputs { study, bundle, fingerprint, collected, power, scripts: &scripts, date: "2026-12-21T00:00:00.000Z" })
}

/// Markdown text as written, its escapes taken out.
fn unescape(s: &str) -> String {
    let mut out = String::new();
    let mut chars = s.chars();
    while let Some(c) = chars.next() {
        if c == '\\' {
            if let Some(n) = chars.next() {
                out.push(n);
            }
        } else {
            out.push(c);
        }
    }
    out
}

/// The lines of the section whose heading starts with `## {number}.`.
fn section(md: &str, number: u32) -> Vec<&str> {
    let start = md.find(&format!("\n## {number}. ")).unwrap_or_else(|| panic!("section {number}: {md}"));
    let rest = &md[start + 1..];
    let end = rest[3..].find("\n## ").map(|e| e + 3).unwrap_or(rest.len());
    rest[..end].lines().collect()
}

/// The field `label` under the heading `### {heading}` (or in the whole section).
fn field(lines: &[&str], heading: Option<&str>, label: &str) -> String {
    let from = heading.map(|h| lines.iter().position(|l| *l == format!("### {h}")).unwrap_or_else(|| panic!("### {h}"))).unwrap_or(0);
    let prefix = format!("- **{label}:** ");
    let line = lines[from..].iter().find(|l| l.starts_with(&prefix)).unwrap_or_else(|| panic!("{label} under {heading:?}: {lines:?}"));
    unescape(&line[prefix.len()..])
}

/// The rows of the first table after the line starting `after`, cells unescaped.
fn table(lines: &[&str], after: &str) -> Vec<Vec<String>> {
    let from = lines.iter().position(|l| l.starts_with(after)).unwrap_or_else(|| panic!("{after}"));
    let start = from + lines[from..].iter().position(|l| l.starts_with('|')).unwrap();
    lines[start..]
        .iter()
        .take_while(|l| l.starts_with('|'))
        .skip(2)
        .map(|l| {
            // Split on the bars that are not escaped.
            let inner = &l[2..l.len() - 2];
            let mut cells = vec![String::new()];
            let mut escaped = false;
            for c in inner.chars() {
                if c == '|' && !escaped {
                    cells.push(String::new());
                } else {
                    cells.last_mut().unwrap().push(c);
                }
                escaped = c == '\\' && !escaped;
            }
            cells.iter().map(|c| unescape(c.trim())).collect()
        })
        .collect()
}

#[test]
fn the_documents_numbers_are_the_study_files_and_the_power_files() {
    let (study, bundle, fingerprint, power) = shipped(|s| s);
    let collected = Collected::NoDatabase("coteach.db".into());
    let doc = write_with(&study, &bundle, &fingerprint, &collected, Some(&power)).unwrap();
    let md = doc.markdown();

    // The sections in the AsPredicted order.
    let titles: Vec<&str> = md.lines().filter(|l| l.starts_with("## ")).collect();
    let starts = [
        "## 1. Data collection",
        "## 2. Hypotheses",
        "## 3. Dependent variables",
        "## 4. Conditions",
        "## 5. Analyses",
        "## 6. Outliers and exclusions",
        "## 7. Sample size",
        "## 8. Anything else",
    ];
    assert_eq!(titles.len(), starts.len(), "{titles:?}");
    for (t, s) in titles.iter().zip(starts) {
        assert!(t.starts_with(s), "{t} is not {s}");
    }
    assert!(section(&md, 1).iter().any(|l| l.starts_with("No data have been collected: there is no database file at coteach.db.")));

    // Each declared hypothesis, as declared.
    let hyp = section(&md, 2);
    for h in &study.hypotheses {
        assert_eq!(field(&hyp, Some(&h.id), "Claim"), h.claim);
        assert_eq!(field(&hyp, Some(&h.id), "Measure"), h.measure.describe());
        assert_eq!(field(&hyp, Some(&h.id), "Test"), h.test_text());
        assert_eq!(field(&hyp, Some(&h.id), "Alpha").parse::<f64>().unwrap(), study.analysis.alpha);
        assert_eq!(field(&hyp, Some(&h.id), "Correction"), study.analysis.correction.word());
    }
    assert!(field(&hyp, Some("H2"), "Intersection-union test").contains("every one of its 2 one-sided comparisons"));
    assert_eq!(hyp.iter().filter(|l| l.starts_with("### ")).count(), study.hypotheses.len());

    // Every scale item with its scale and reversal.
    let dv = section(&md, 3);
    let items = table(&dv, "At the end, agreement items");
    let scored: Vec<_> = study.survey.items.iter().filter(|i| !i.is_attention()).collect();
    assert_eq!(items.len(), scored.len());
    for it in scored {
        let row = items.iter().find(|r| r[1] == it.id).unwrap();
        assert_eq!((row[0].as_str(), row[2].as_str(), row[3] == "yes"), (it.scale.as_str(), it.text.as_str(), it.reverse), "{}", it.id);
    }

    // The teaching sets' lengths and losses from the bundle.
    let cond = section(&md, 4);
    let sets = table(&cond, "The teaching sets, from the teaching bundle");
    assert_eq!(sets.len(), 3 * study.configurations.len());
    for row in &sets {
        let c = study.condition(&row[0]).unwrap();
        let k = c.method.complexity().unwrap();
        let level = bundle.configurations.iter().find(|b| b.name == row[1]).unwrap().levels.iter().find(|l| l.k == k).unwrap();
        assert_eq!(row[2], k.to_string());
        assert_eq!(row[3].parse::<usize>().unwrap(), level.demonstrations.len());
        assert_eq!(row[4].parse::<usize>().unwrap(), level.demonstrated_steps);
        assert!((row[5].parse::<f64>().unwrap() - level.loss_max).abs() < 5e-5);
    }

    // The mixed model's formula as the analysis fits it.
    let an = section(&md, 5);
    let code = |f: &str| an.windows(3).any(|w| w == ["````", f, "````"]);
    assert!(code(PRIMARY_FORMULA) && code(INTERACTION_FORMULA), "{an:?}");

    // Every exclusion rule with its bound.
    let ex = section(&md, 6);
    let rules = table(&ex, "6 exclusion rules");
    assert_eq!(rules.len(), study.exclusions.len());
    for (row, r) in rules.iter().zip(&study.exclusions) {
        assert_eq!((row[0].as_str(), row[1].as_str()), (r.id.as_str(), r.reason.as_str()));
        if !matches!(r.bound, Bound::Flag) {
            assert!(row[2].ends_with(&r.bound_text()), "{row:?}");
        }
    }

    // The sample size and the power table.
    let ss = section(&md, 7);
    let sample = study.sample.as_ref().unwrap();
    assert_eq!(field(&ss, None, "Participants per condition").parse::<u32>().unwrap(), sample.per_condition);
    assert_eq!(field(&ss, None, "Participants in all").parse::<u32>().unwrap(), sample.per_condition * study.conditions.len() as u32);
    assert_eq!(field(&ss, None, "Stopping rule"), sample.stopping_rule);
    let shares = table(&ss, "Justification:");
    assert_eq!(shares.len(), power.grid.len());
    for (row, n) in shares.iter().zip(&power.grid) {
        assert_eq!(row[0], n.to_string());
        for (cell, h) in row[1..].iter().zip(&power.hypotheses) {
            let s = h.support.iter().find(|s| s.n == *n).unwrap();
            assert_eq!(cell, &format!("{:.2} [{:.2}, {:.2}]", s.share, s.low, s.high));
        }
    }
    let justification = ss.iter().find(|l| l.starts_with("Justification:")).unwrap();
    assert!(justification.contains(&format!("seed {}; R = {} replications", power.seed, power.replications)), "{justification}");
    let needed = table(&ss, "| hypothesis | n per condition for 80 % power");
    for (row, h) in needed.iter().zip(&power.hypotheses) {
        let text = |n: Option<u32>| n.map(|n| n.to_string()).unwrap_or_else(|| "not reached up to 160".into());
        assert_eq!((row[0].as_str(), row[1].clone(), row[2].clone()), (h.id.as_str(), text(h.n_for_80), text(h.n_for_90)));
    }
    let bots = table(&ss, "The simulated participants differ");
    assert_eq!(bots.len(), power.bots.len());
    assert!(ss.contains(&"At the declared 40 per condition the simulated power is H1 0.86, H2 0.37, H3 0.83."), "{ss:?}");

    // The fingerprint and the scripts' hashes.
    let other = section(&md, 8);
    assert!(other.contains(&fingerprint.as_str()), "the fingerprint in full");
    let hashes = table(&other, "The analysis scripts shipped with the exports, by SHA-256");
    assert_eq!(hashes, script_hashes().into_iter().map(|h| vec![h.file, h.sha256]).collect::<Vec<_>>());
    use sha2::{Digest, Sha256};
    assert_eq!(hashes[0][1], hex::encode(Sha256::digest(include_str!("../analysis/scripts/analysis.py").as_bytes())));
    let square = table(&other, "The 4 rounds follow a balanced Latin square");
    assert_eq!(square.len(), 4);
    assert_eq!(square[0][1..], ["divide_by_kind", "robot_leads", "robot_solo", "human_solo"]);
}

#[test]
fn the_data_collected_counts_the_versions_participants_by_phase() {
    let (study, bundle, fingerprint, _) = shipped(|s| s);
    let md = |collected: Collected| write_with(&study, &bundle, &fingerprint, &collected, None).unwrap().markdown();
    let db = |this_version: Tally, other_versions| Collected::Database { path: "study.db".into(), this_version, other_versions };
    let none = md(db(Tally { simulated: 3, ..Default::default() }, vec![]));
    assert!(none.contains("No data have been collected: the database study.db holds no pilot or live participant"), "{none}");
    assert!(none.contains("It also holds 3 simulated participants"));
    let pilot = md(db(Tally { pilot: 1, ..Default::default() }, vec![(Some("ab".repeat(32)), Tally { live: 5, ..Default::default() })]));
    assert!(pilot.contains("Pilot data only: the database study.db holds 1 pilot participant of this study version"), "{pilot}");
    assert!(pilot.contains(&format!("| {} | 0 | 5 | 0 |", "ab".repeat(6))), "{pilot}");
    let live = md(db(Tally { pilot: 2, live: 7, simulated: 0 }, vec![]));
    assert!(live.contains("Yes, live data: the database study.db holds 7 live participants of this study version (2 in the pilot, 7 live and 0 simulated)."), "{live}");
    assert!(live.contains("No power analysis accompanies this pre-registration."));
}

#[test]
fn a_study_without_hypotheses_or_a_sample_is_refused() {
    let without_hypotheses = |s: String| s[..s.find("[[hypotheses]]").unwrap()].to_string() + &s[s.find("\n[sample]").unwrap()..];
    let (study, ..) = shipped(without_hypotheses);
    assert!(!study.hypotheses_declared);
    let e = check_study(&study).unwrap_err();
    assert_eq!(e, Refusal::NoHypotheses);
    assert!(e.to_string().starts_with("the study file declares no hypotheses"), "{e}");

    let without_sample = |s: String| s[..s.find("\n# The sample the study recruits for").unwrap()].to_string();
    let (study, bundle, fingerprint, _) = shipped(without_sample);
    let e = write_with(&study, &bundle, &fingerprint, &Collected::NoDatabase("x".into()), None).unwrap_err();
    assert_eq!(e, Refusal::NoSample);
    assert!(e.to_string().contains("Add a [sample] table with per_condition"), "{e}");
}

#[test]
fn a_power_file_of_another_study_is_refused_naming_the_difference() {
    let (study, bundle, fingerprint, power) = shipped(|s| s);
    let refused = |p: &PowerFile| match write_with(&study, &bundle, &fingerprint, &Collected::NoDatabase("x".into()), Some(p)) {
        Err(Refusal::OtherPower(d)) => d,
        other => panic!("{other:?}"),
    };
    let mut other = power.clone();
    other.study_version = "0".repeat(64);
    let d = refused(&other);
    assert_eq!(d, [format!("it simulated study version 000000000000, the study file is version {}", version::short(&fingerprint))]);
    let mut other = power.clone();
    other.alpha = 0.01;
    other.hypotheses[1].statement = "Something else.".into();
    other.hypotheses.pop();
    let d = refused(&other);
    assert!(d.contains(&"alpha 0.01 there, 0.05 in the study file".to_string()), "{d:?}");
    assert!(d.iter().any(|l| l.starts_with("hypothesis H2: statement \"Something else.\" there")), "{d:?}");
    assert!(d.contains(&"hypothesis H3 is not in the power file".to_string()), "{d:?}");
    let e = Refusal::OtherPower(d).to_string();
    assert!(e.starts_with("the power file is not of this study:\n  - alpha 0.01"), "{e}");

    let empty = POWER.replacen("\"grid\": [10, 20, 40, 80, 160]", "\"grid\": []", 1);
    let e = PowerFile::parse(&empty).unwrap_err();
    assert!(e.starts_with("the power file's grid is empty"), "{e}");
}

#[test]
fn the_page_is_the_document_escaped() {
    let (study, bundle, fingerprint, power) =
        shipped(|s| s.replace("Participants will collaborate more optimally", "Participants <b>&</b> 'robots' will collaborate more optimally"));
    let doc = write_with(&study, &bundle, &fingerprint, &Collected::NoDatabase("x".into()), Some(&power));
    // The claim changed, so the power file's statement of H1 differs: it is refused ...
    assert!(matches!(doc, Err(Refusal::OtherPower(_))));
    // ... and without it the page escapes the claim.
    let page = write_with(&study, &bundle, &fingerprint, &Collected::NoDatabase("x".into()), None).unwrap().html();
    assert!(page.contains("Participants &lt;b&gt;&amp;&lt;/b&gt; &#39;robots&#39; will collaborate"), "escaped");
    assert!(!page.contains("<b>"));
    assert!(page.contains("@media print"), "readable printed");
    assert!(!page.contains("<script") && !page.contains("<link"), "self-contained");
}
