//! Which participants a figure, an analysis or an export uses, defined once: the study
//! version, the phase, and the simulated participants. The dashboard, every admin API
//! figure, `coteach export` and the shipped scripts (through the export's metadata) use
//! this one definition. What the analysis then keeps of them (finished, not excluded) is
//! the analysis's own rule (`analysis::results`).

use super::Phase;
use serde::Serialize;

/// Which participants count: simulated ones as asked.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SimulatedFilter {
    /// People only (the default for the paper's figures).
    #[default]
    Exclude,
    Include,
    Only,
}

impl SimulatedFilter {
    pub fn parse(s: Option<&str>) -> SimulatedFilter {
        match s {
            Some("include") => SimulatedFilter::Include,
            Some("only") => SimulatedFilter::Only,
            _ => SimulatedFilter::Exclude,
        }
    }
    pub fn keeps(self, simulated: bool) -> bool {
        match self {
            SimulatedFilter::Exclude => !simulated,
            SimulatedFilter::Include => true,
            SimulatedFilter::Only => simulated,
        }
    }
    pub fn as_str(self) -> &'static str {
        match self {
            SimulatedFilter::Exclude => "exclude",
            SimulatedFilter::Include => "include",
            SimulatedFilter::Only => "only",
        }
    }
}

/// The phases shown: by default the live study (with its bots when the simulated filter
/// asks for them), or one phase, or all.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum PhaseChoice {
    #[default]
    Live,
    Pilot,
    All,
}

impl PhaseChoice {
    /// `live` (and empty), `pilot`, `all`; `simulated` means the simulated phase only, which
    /// the simulated filter says (`SimulatedFilter::Only`), so it keeps every phase here.
    pub fn parse(s: Option<&str>) -> Option<PhaseChoice> {
        match s.map(str::trim) {
            None | Some("") | Some("live") => Some(PhaseChoice::Live),
            Some("pilot") => Some(PhaseChoice::Pilot),
            Some("all") | Some("simulated") => Some(PhaseChoice::All),
            Some(_) => None,
        }
    }
    pub fn as_str(self) -> &'static str {
        match self {
            PhaseChoice::Live => "live",
            PhaseChoice::Pilot => "pilot",
            PhaseChoice::All => "all",
        }
    }
}

/// The participants of one version (or every version), in one phase (or every phase),
/// with or without the simulated ones.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize)]
pub struct Selection {
    /// A study-version fingerprint or its first characters; `None`: every version.
    pub version: Option<String>,
    pub phase: PhaseChoice,
    pub simulated: SimulatedFilter,
}

/// A version as the dashboard and `coteach export` name it: `current` (and empty) is the
/// running study file's `current` fingerprint, `all` every version (`None`), anything else a
/// fingerprint or its first characters.
pub fn version_choice(s: Option<&str>, current: &str) -> Option<String> {
    match s.map(str::trim) {
        None | Some("") | Some("current") => Some(current.to_string()),
        Some("all") => None,
        Some(v) => Some(v.to_ascii_lowercase()),
    }
}

impl Selection {
    /// The selection `coteach export` is asked for: `version` as `version_choice` reads it,
    /// `phase` live, pilot or all, `simulated` exclude, include or only. Unlike the
    /// dashboard's query, which falls back to its defaults, a word it does not know is an
    /// error: an export of other participants than the ones asked for would go unnoticed.
    pub fn parse(version: &str, phase: &str, simulated: &str, current: &str) -> Result<Selection, String> {
        let phase = match phase.trim() {
            "live" => PhaseChoice::Live,
            "pilot" => PhaseChoice::Pilot,
            "all" => PhaseChoice::All,
            other => return Err(format!("--phase {other:?}: live, pilot or all")),
        };
        let simulated = match simulated.trim() {
            "exclude" => SimulatedFilter::Exclude,
            "include" => SimulatedFilter::Include,
            "only" => SimulatedFilter::Only,
            other => return Err(format!("--simulated {other:?}: exclude, include or only")),
        };
        let version = version_choice(Some(version), current);
        if let Some(v) = &version
            && (v.is_empty() || !v.chars().all(|c| c.is_ascii_hexdigit()))
        {
            return Err(format!("--version {v:?}: current, all, or a fingerprint (or its first characters) as the dashboard lists them"));
        }
        Ok(Selection { version, phase, simulated })
    }

    /// The analysis's default: the live people of the given version.
    pub fn live(version: &str) -> Selection {
        Selection { version: Some(version.to_string()), phase: PhaseChoice::Live, simulated: SimulatedFilter::Exclude }
    }

    /// Whether a participant of this version, phase and kind is in the selection. A
    /// participant of no recorded version (a database not opened by `serve` since versions
    /// were recorded) is in every version. Bots are in the simulated phase: the live
    /// selection keeps them when the simulated filter includes them.
    pub fn keeps(&self, version: Option<&str>, phase: Phase, simulated: bool) -> bool {
        let version_ok = match (&self.version, version) {
            (None, _) | (_, None) => true,
            (Some(v), Some(pv)) => pv.starts_with(v.as_str()),
        };
        let phase_ok = match (self.phase, phase) {
            (PhaseChoice::All, _) => true,
            (_, Phase::Simulated) => self.simulated != SimulatedFilter::Exclude,
            (PhaseChoice::Live, p) => p == Phase::Live,
            (PhaseChoice::Pilot, p) => p == Phase::Pilot,
        };
        version_ok && phase_ok && self.simulated.keeps(simulated)
    }

    /// In words, for pages, reports and the export's metadata.
    pub fn describe(&self) -> String {
        let version = match &self.version {
            Some(v) => format!("study version {}", &v[..v.len().min(12)]),
            None => "every study version".into(),
        };
        let phase = match self.phase {
            PhaseChoice::Live => "the live study",
            PhaseChoice::Pilot => "the pilot",
            PhaseChoice::All => "every phase",
        };
        let who = match self.simulated {
            SimulatedFilter::Exclude => "people only",
            SimulatedFilter::Include => "people and simulated participants",
            SimulatedFilter::Only => "simulated participants only",
        };
        format!("{version}, {phase}, {who}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_selection_keeps_its_version_phase_and_kind() {
        let v = "ab".repeat(32);
        let live = Selection::live(&v);
        assert!(live.keeps(Some(&v), Phase::Live, false));
        assert!(live.keeps(None, Phase::Live, false), "a participant of no recorded version is in every version");
        assert!(!live.keeps(Some(&"cd".repeat(32)), Phase::Live, false));
        assert!(!live.keeps(Some(&v), Phase::Pilot, false));
        assert!(!live.keeps(Some(&v), Phase::Simulated, true));
        let with_bots = Selection { simulated: SimulatedFilter::Include, ..live.clone() };
        assert!(with_bots.keeps(Some(&v), Phase::Simulated, true) && with_bots.keeps(Some(&v), Phase::Live, false));
        let bots = Selection { simulated: SimulatedFilter::Only, ..live.clone() };
        assert!(bots.keeps(Some(&v), Phase::Simulated, true) && !bots.keeps(Some(&v), Phase::Live, false));
        let pilot = Selection { version: None, phase: PhaseChoice::Pilot, simulated: SimulatedFilter::Exclude };
        assert!(pilot.keeps(Some(&v), Phase::Pilot, false) && !pilot.keeps(Some(&v), Phase::Live, false));
        assert_eq!(PhaseChoice::parse(Some("simulated")), Some(PhaseChoice::All));
        assert_eq!(PhaseChoice::parse(Some("moon")), None);
        assert_eq!(live.describe(), format!("study version {}, the live study, people only", &v[..12]));
    }

    #[test]
    fn the_export_command_asks_for_a_selection_in_the_dashboard_words() {
        let v = "ab".repeat(32);
        assert_eq!(Selection::parse("current", "live", "exclude", &v), Ok(Selection::live(&v)));
        let all = Selection::parse("all", "all", "include", &v).unwrap();
        assert_eq!(all, Selection { version: None, phase: PhaseChoice::All, simulated: SimulatedFilter::Include });
        let pilot = Selection::parse("ABCD", "pilot", "only", &v).unwrap();
        assert_eq!(pilot, Selection { version: Some("abcd".into()), phase: PhaseChoice::Pilot, simulated: SimulatedFilter::Only });
        assert!(Selection::parse("current", "simulated", "exclude", &v).is_err());
        assert!(Selection::parse("current", "live", "yes", &v).is_err());
        assert!(Selection::parse("last week", "live", "exclude", &v).is_err());
        assert_eq!(version_choice(None, &v), Some(v.clone()));
        assert_eq!(version_choice(Some(" all "), &v), None);
    }
}
