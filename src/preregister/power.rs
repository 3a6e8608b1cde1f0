//! The power analysis a pre-registration justifies its sample size with: the JSON that
//! `coteach simulate --power --power-out FILE` writes, checked against the study it is for.

use crate::study::Study;
use serde::{Deserialize, Serialize};

/// One hypothesis's simulated support at one number of participants per condition.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Support {
    pub n: u32,
    /// The share of replications that supported the hypothesis, with its Monte Carlo interval.
    pub share: f64,
    pub low: f64,
    pub high: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PowerHypothesis {
    pub id: String,
    pub statement: String,
    pub test: String,
    pub support: Vec<Support>,
    /// The smallest n of the grid with a share of at least 0.8 (0.9); none when the grid
    /// reaches none.
    pub n_for_80: Option<u32>,
    pub n_for_90: Option<u32>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PowerFile {
    /// The fingerprint of the study version simulated.
    pub study_version: String,
    pub seed: u64,
    pub replications: u32,
    /// Participants per condition simulated.
    pub grid: Vec<u32>,
    pub alpha: f64,
    pub correction: String,
    pub seconds: f64,
    /// Each simulated participant's parameter and the distribution it was drawn from, in words.
    pub bots: serde_json::Map<String, serde_json::Value>,
    pub hypotheses: Vec<PowerHypothesis>,
}

impl PowerFile {
    pub fn parse(text: &str) -> Result<PowerFile, String> {
        let p: PowerFile = serde_json::from_str(text).map_err(|e| format!("the power file is not the JSON of `coteach simulate --power --power-out`: {e}"))?;
        if p.grid.is_empty() {
            return Err(
                "the power file's grid is empty: it simulated no number of participants per condition; run `coteach simulate --power` with a grid (e.g. 10,20,40,80,160)".into()
            );
        }
        if p.replications == 0 {
            return Err("the power file has 0 replications: its shares say nothing".into());
        }
        Ok(p)
    }

    /// What makes this power analysis one of another study than `study` (version
    /// `fingerprint`), one line each; empty when it is this study's.
    pub fn differences(&self, study: &Study, fingerprint: &str) -> Vec<String> {
        use crate::study::version::short;
        let mut out = Vec::new();
        if self.study_version != fingerprint {
            out.push(format!("it simulated study version {}, the study file is version {}", short(&self.study_version), short(fingerprint)));
        }
        if self.alpha != study.analysis.alpha {
            out.push(format!("alpha {} there, {} in the study file", self.alpha, study.analysis.alpha));
        }
        if self.correction != study.analysis.correction.word() {
            out.push(format!("correction {} there, {} in the study file", self.correction, study.analysis.correction.word()));
        }
        for h in &study.hypotheses {
            match self.hypotheses.iter().find(|p| p.id == h.id) {
                None => out.push(format!("hypothesis {} is not in the power file", h.id)),
                Some(p) if p.statement != h.claim => out.push(format!("hypothesis {}: statement {:?} there, {:?} in the study file", h.id, p.statement, h.claim)),
                Some(p) if p.test != h.test_text() => out.push(format!("hypothesis {}: test {:?} there, {:?} in the study file", h.id, p.test, h.test_text())),
                Some(_) => {}
            }
        }
        for p in self.hypotheses.iter().filter(|p| !study.hypotheses.iter().any(|h| h.id == p.id)) {
            out.push(format!("hypothesis {} is not declared in the study file", p.id));
        }
        for p in &self.hypotheses {
            let ns: Vec<u32> = p.support.iter().map(|s| s.n).collect();
            if ns != self.grid {
                out.push(format!("hypothesis {}: support at n = {ns:?}, not at the grid {:?}", p.id, self.grid));
            }
        }
        out
    }
}
