//! The study's statistics, on plain numbers, in one place: what the analysis page, the
//! dashboard, the exports' scripts and `simulate`'s prediction compute across participants.
//!
//! - [`descriptive`]: mean, standard deviation and error, median, the 95% t interval of a
//!   mean, percentiles; every other figure is built on these.
//! - [`inference`]: the hypotheses' tests (one-sided Welch's t and planned contrast, Holm's
//!   adjustment) and their robustness checks, Cohen's d, Welch's interval of a difference.
//! - [`power`]: power and sample size of a two-sample t test.
//! - [`flow`]: the participant flow (CONSORT) and differential attrition.
//! - [`mixed`]: the primary model, a linear mixed model fitted by REML.
//! - [`results`]: the results by condition and the tests of H1-H3 from one record per
//!   participant.
//! - [`scripts`]: the Python and R scripts shipped with every export, which recompute the
//!   results from the CSV files.
//!
//! The measures of one game (fluency, the performance ratio) are the study's own and stay
//! in `study`.

pub mod descriptive;
pub mod flow;
pub mod inference;
pub mod mixed;
pub mod power;
pub mod results;
pub mod scripts;
