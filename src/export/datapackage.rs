//! `datapackage.json`: the machine-readable codebook, a Frictionless Data Package
//! (tabular-data-package profile) with one resource per CSV of the analysis export, every
//! column's type and, for factors, its levels. The CSV codebook is made from the same
//! columns, so the two cannot disagree.

use super::{Exporter, Table};
use crate::study::{DemographicKind, Stage};
use serde::Serialize;

pub const FILE_NAME: &str = "datapackage.json";

#[derive(Debug, Serialize)]
pub struct DataPackage {
    pub profile: &'static str,
    pub name: &'static str,
    pub title: String,
    pub description: String,
    pub created: String,
    pub resources: Vec<Resource>,
    /// The study's declared hypotheses and their analysis plan (a custom property, which the
    /// Data Package standard allows): the shipped scripts test exactly these.
    pub analysis: DeclaredAnalysis,
    /// Which participants the files hold (a custom property): the shipped scripts analyse
    /// these and no others, and say which they are.
    pub selection: ExportedSelection,
}

#[derive(Debug, Serialize)]
pub struct ExportedSelection {
    /// `version` (a fingerprint or its first characters, null for every version), `phase`
    /// (live, pilot or all) and `simulated` (exclude, include or only).
    #[serde(flatten)]
    pub selection: crate::study::selection::Selection,
    /// The participants kept: the rows of participants.csv, finished or not, excluded or not.
    pub participants: i64,
    /// The selection in words.
    pub description: String,
}

#[derive(Debug, Serialize)]
pub struct DeclaredAnalysis {
    pub alpha: f64,
    pub correction: &'static str,
    /// False when the study file declares none and these are the paper's H1-H3.
    pub declared: bool,
    pub hypotheses: Vec<crate::study::plan::Hypothesis>,
    /// The conditions in the study's order (the tables'), and in the models' level order
    /// (the first is the reference), as the server analyses them.
    pub conditions: Vec<String>,
    pub model_conditions: Vec<String>,
}

#[derive(Debug, Serialize)]
pub struct Resource {
    pub name: String,
    pub path: String,
    pub profile: &'static str,
    pub format: &'static str,
    pub mediatype: &'static str,
    pub encoding: &'static str,
    pub dialect: Dialect,
    pub schema: Schema,
}

#[derive(Debug, Serialize)]
pub struct Dialect {
    pub delimiter: &'static str,
    pub header: bool,
    #[serde(rename = "quoteChar")]
    pub quote_char: &'static str,
    #[serde(rename = "doubleQuote")]
    pub double_quote: bool,
}

#[derive(Debug, Serialize)]
pub struct Schema {
    pub fields: Vec<Field>,
    #[serde(rename = "missingValues")]
    pub missing_values: Vec<&'static str>,
}

#[derive(Debug, Serialize)]
pub struct Field {
    pub name: String,
    #[serde(rename = "type")]
    pub ty: &'static str,
    pub description: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub format: Option<&'static str>,
    #[serde(rename = "trueValues", skip_serializing_if = "Option::is_none")]
    pub true_values: Option<Vec<&'static str>>,
    #[serde(rename = "falseValues", skip_serializing_if = "Option::is_none")]
    pub false_values: Option<Vec<&'static str>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub constraints: Option<Constraints>,
}

#[derive(Debug, Serialize)]
pub struct Constraints {
    #[serde(rename = "enum")]
    pub levels: Vec<String>,
}

/// The codebook's type names, as the CSV codebook spells them.
pub const TYPES: [&str; 6] = ["string", "factor", "integer", "number", "logical", "datetime"];

impl Exporter<'_> {
    /// The levels of a factor column: every value it can hold (besides NA). A factor
    /// without levels is a bug the data-package test catches.
    pub fn levels(&self, table: Table, column: &str) -> Option<Vec<String>> {
        let study = self.study;
        let configurations = || study.configurations.iter().map(|c| c.name.clone());
        let actions = || std::iter::once("none".to_string()).chain(study.kinds.names().iter().cloned()).collect();
        let owned = |v: &[&str]| v.iter().map(|s| s.to_string()).collect();
        Some(match column {
            "condition" if table == Table::Flow => study.conditions.iter().map(|c| c.name.clone()).chain(std::iter::once("all".to_string())).collect(),
            "condition" => study.conditions.iter().map(|c| c.name.clone()).collect(),
            // Practice games are in rounds.csv and turns.csv, flagged.
            "configuration" => configurations().chain(std::iter::once(study.practice.name.clone())).collect(),
            "strategy_choice" => configurations().collect(),
            "stage" => Stage::ALL.iter().map(|s| s.as_str().to_string()).collect(),
            "status" if table == Table::ProlificApprovals => owned(&["APPROVE", "RETURN", "REVIEW"]),
            "status" => owned(&["completed", "active", "abandoned"]),
            "human" | "robot" | "optimal_human" => actions(),
            "item" => study.survey.items.iter().map(|i| i.id.clone()).collect(),
            "scale" => study.survey.scales(),
            "check" => study
                .comprehension
                .iter()
                .flat_map(|c| c.items.iter().map(|i| i.id.clone()))
                .chain(study.survey.items.iter().filter(|i| i.is_attention()).map(|i| i.id.clone()))
                .collect(),
            "kind" if table == Table::Checks => owned(&["comprehension", "attention"]),
            "table" if table == Table::Flow => owned(&["flow", "broken"]),
            "material" => owned(&["demonstration", "score_sheet"]),
            // The methods of the study's conditions, in their order.
            "teaching" => study.conditions.iter().map(|c| c.method.word().to_string()).fold(Vec::new(), |mut v, w| {
                if !v.contains(&w) {
                    v.push(w);
                }
                v
            }),
            "phase" => owned(&["pilot", "live", "simulated"]),
            "action" if table == Table::Audit => owned(&["exclude", "include", "delete", "phase"]),
            "type" if table == Table::Codebook => owned(&TYPES),
            "file" if table == Table::Codebook => Table::documented().map(|t| t.file_name().to_string()).collect(),
            c => match c.strip_prefix("demographic_").and_then(|id| study.demographics.iter().find(|d| d.id == id)) {
                Some(d) => match &d.kind {
                    DemographicKind::Choice(choices) => choices.clone(),
                    DemographicKind::Number => return None,
                },
                None => return None,
            },
        })
    }

    pub async fn data_package(&self) -> crate::store::StoreResult<DataPackage> {
        let resources = Table::ANALYSIS
            .iter()
            .map(|&t| Resource {
                name: t.file_name().trim_end_matches(".csv").to_string(),
                path: t.file_name().to_string(),
                profile: "tabular-data-resource",
                format: "csv",
                mediatype: "text/csv",
                encoding: "utf-8",
                dialect: Dialect { delimiter: ",", header: true, quote_char: "\"", double_quote: true },
                schema: Schema { fields: self.columns(t).into_iter().map(|(name, ty, description)| self.field(t, name, ty, description)).collect(), missing_values: vec!["NA"] },
            })
            .collect();
        let participants = self.store.count_selected(&self.selection).await?;
        Ok(DataPackage {
            profile: "tabular-data-package",
            name: "coteach-export",
            title: self.study.title.clone(),
            description:
                "Tidy tables of a coteach study; see codebook.csv for the same columns as a table. Times are ISO-8601 UTC, NA marks a missing value, logicals are TRUE/FALSE."
                    .into(),
            created: crate::store::now(),
            resources,
            analysis: DeclaredAnalysis {
                alpha: self.study.analysis.alpha,
                correction: self.study.analysis.correction.word(),
                declared: self.study.hypotheses_declared,
                hypotheses: self.study.hypotheses.clone(),
                conditions: self.study.conditions.iter().map(|c| c.name.clone()).collect(),
                model_conditions: crate::analysis::results::model_conditions(self.study),
            },
            selection: ExportedSelection { selection: self.selection.clone(), participants, description: self.selection.describe() },
        })
    }

    fn field(&self, table: Table, name: String, ty: &'static str, description: String) -> Field {
        let mut f = Field { ty: "string", format: None, true_values: None, false_values: None, constraints: None, description, name };
        match ty {
            "integer" | "number" | "string" => f.ty = ty,
            "logical" => {
                f.ty = "boolean";
                f.true_values = Some(vec!["TRUE"]);
                f.false_values = Some(vec!["FALSE"]);
            }
            "datetime" => {
                f.ty = "datetime";
                f.format = Some("default");
            }
            "factor" => f.constraints = self.levels(table, &f.name).map(|levels| Constraints { levels }),
            other => unreachable!("a column of unknown type {other}"),
        }
        f
    }
}
