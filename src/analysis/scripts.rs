//! The analysis scripts that go with every export: each loads the CSV files and prints the
//! analysis page's table, tests and mixed model (`tests/api/scripts.rs` checks them).

/// File name and text of each script.
pub const ANALYSIS_SCRIPTS: [(&str, &str); 2] = [("analysis.py", include_str!("scripts/analysis.py")), ("analysis.R", include_str!("scripts/analysis.R"))];
