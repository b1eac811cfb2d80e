//! The thesis's experiments, rerun in the simulator: `hubo experiment NAME`.
//!
//! Each experiment is a set of independent runs, each with its own simulated robot
//! ([`lockstep::Sim`], stepped at hubod's 100 Hz in lock-step), run in parallel over a
//! thread pool; results are gathered by index, so the numbers never depend on the order the runs
//! finished in. Each experiment gives an [`Outcome`]: a Markdown table with the thesis's figures
//! beside ours, CSV, an SVG picture, JSON, and its simulated [`Case`]s, from which `all` builds
//! one confusion table per stability method.

pub mod climb_map;
pub mod climbing;
pub mod ladder;
pub mod ladder_distance;
pub mod ladder_four_point;
pub mod lockstep;
pub mod plot;
pub mod static_bounds;
pub mod walking;
pub mod zmp_lean;

use std::fmt::Write as _;

/// The experiments, by the name `hubo experiment` takes.
pub const NAMES: [&str; 7] = [
    "static-bounds",
    "zmp-lean",
    "ladder-four-point",
    "ladder-distance",
    "walk-map",
    "walk-feedback",
    "walk-push",
];

/// How to run.
#[derive(Debug, Clone, Copy)]
pub struct Options {
    /// Runs at once (threads, each with its own simulator), ≥ 1.
    pub jobs: usize,
    /// A few cases only: what the CI tests run.
    pub quick: bool,
}

/// Told as runs are planned and finished (a progress bar).
pub trait Progress: Sync {
    /// `runs` more runs are planned.
    fn add(&self, runs: u64);
    /// One run finished.
    fn done(&self);
}

/// No progress shown.
pub struct Quiet;

impl Progress for Quiet {
    fn add(&self, _: u64) {}
    fn done(&self) {}
}

/// A method's verdict on one case.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// Predicted stable.
    Stable,
    /// Predicted to fall.
    Falls,
    /// The method does not apply (e.g. ZMP off flat ground) or could not run.
    NotApplicable,
}

impl From<bool> for Verdict {
    fn from(stable: bool) -> Self {
        if stable { Self::Stable } else { Self::Falls }
    }
}

/// One simulated case: what physics did and what each method had predicted.
#[derive(Debug, Clone, PartialEq)]
pub struct Case {
    /// The experiment it belongs to.
    pub experiment: &'static str,
    /// Which case (pose and parameter), for people.
    pub label: String,
    /// The simulated robot fell (tipped, lost its grip).
    pub fell: bool,
    /// By method name.
    pub verdicts: Vec<(&'static str, Verdict)>,
}

/// What an experiment produced.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// Its `hubo experiment` name.
    pub name: &'static str,
    /// A heading.
    pub title: String,
    /// The table(s), thesis beside ours, and notes.
    pub markdown: String,
    /// The same rows as CSV.
    pub csv: String,
    /// The picture.
    pub svg: String,
    /// Everything, for scripts.
    pub json: serde_json::Value,
    /// Every simulated case with every method's verdict.
    pub cases: Vec<Case>,
}

/// An experiment that cannot run: the reason names what is wrong.
#[derive(Debug, thiserror::Error)]
pub enum ExperimentError {
    /// Not one of [`NAMES`] (or "all").
    #[error("unknown experiment '{name}': the experiments are {}, and all", NAMES.join(", "))]
    Unknown {
        /// What was asked for.
        name: String,
    },
    /// `jobs` out of range.
    #[error("--jobs {jobs}: must be 1-256")]
    Jobs {
        /// What was asked for.
        jobs: usize,
    },
    /// A run failed to set up or to run.
    #[error("{experiment}: {reason}")]
    Failed {
        /// Which experiment.
        experiment: &'static str,
        /// Why.
        reason: String,
    },
}

/// Runs the experiment `name`; "all" runs each in turn and adds the confusion tables.
pub fn run(
    name: &str,
    opts: &Options,
    progress: &dyn Progress,
) -> Result<Vec<Outcome>, ExperimentError> {
    if !(1..=256).contains(&opts.jobs) {
        return Err(ExperimentError::Jobs { jobs: opts.jobs });
    }
    let names: Vec<&'static str> = if name == "all" {
        // The stability experiments, whose cases the confusion tables count; the walks run by
        // name (walk-map alone is 109 walks).
        NAMES
            .iter()
            .copied()
            .filter(|n| !n.starts_with("walk-"))
            .collect()
    } else {
        vec![
            NAMES
                .iter()
                .copied()
                .find(|n| *n == name)
                .ok_or_else(|| ExperimentError::Unknown { name: name.into() })?,
        ]
    };
    let mut out = Vec::new();
    for n in names {
        let result = match n {
            "static-bounds" => static_bounds::run(opts, progress),
            "zmp-lean" => zmp_lean::run(opts, progress),
            "ladder-four-point" => ladder_four_point::run(opts, progress),
            "walk-map" => walking::map(opts, progress),
            "walk-feedback" => walking::feedback(opts, progress),
            "walk-push" => walking::push(opts, progress),
            _ => ladder_distance::run(opts, progress),
        };
        out.push(result.map_err(|reason| ExperimentError::Failed {
            experiment: n,
            reason,
        })?);
    }
    if name == "all" {
        out.push(confusion(&out));
    }
    Ok(out)
}

/// Runs `work` on every item over `jobs` threads, results in the items' order; the first error
/// wins.
pub fn parallel<T: Sync, R: Send>(
    jobs: usize,
    items: &[T],
    work: impl Fn(&T) -> Result<R, String> + Sync,
) -> Result<Vec<R>, String> {
    use rayon::prelude::*;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs)
        .build()
        .map_err(|e| format!("could not start {jobs} threads: {e}"))?;
    pool.install(|| items.par_iter().map(&work).collect())
}

/// Counts of one method against physics.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Confusion {
    /// Predicted stable, stood.
    pub true_stable: usize,
    /// Predicted stable, fell: the dangerous mistake.
    pub false_stable: usize,
    /// Predicted to fall, fell.
    pub true_falls: usize,
    /// Predicted to fall, stood: the conservative mistake.
    pub false_falls: usize,
    /// The method did not apply.
    pub not_applicable: usize,
}

/// Per method, in order of first appearance, its counts over `cases`.
pub fn confusion_counts(cases: &[Case]) -> Vec<(&'static str, Confusion)> {
    let mut out: Vec<(&'static str, Confusion)> = Vec::new();
    for case in cases {
        for &(method, verdict) in &case.verdicts {
            let i = match out.iter().position(|(m, _)| *m == method) {
                Some(i) => i,
                None => {
                    out.push((method, Confusion::default()));
                    out.len() - 1
                }
            };
            let c = &mut out[i].1;
            match (verdict, case.fell) {
                (Verdict::Stable, false) => c.true_stable += 1,
                (Verdict::Stable, true) => c.false_stable += 1,
                (Verdict::Falls, true) => c.true_falls += 1,
                (Verdict::Falls, false) => c.false_falls += 1,
                (Verdict::NotApplicable, _) => c.not_applicable += 1,
            }
        }
    }
    out
}

/// The confusion tables of every case of `outcomes`: "stable" is the positive class, so a false
/// positive is a fall the method called stable.
fn confusion(outcomes: &[Outcome]) -> Outcome {
    let cases: Vec<Case> = outcomes.iter().flat_map(|o| o.cases.clone()).collect();
    let mut counts = confusion_counts(&cases);
    // The planned hull methods together (the ladder adds depths 3-4), then the ZMP, then the
    // online estimates.
    counts.sort_by_key(|(m, _)| match *m {
        "zmp" => 1,
        m if m.contains("online") => 2,
        _ => 0,
    });
    let mut md = format!(
        "Over {} simulated cases ({}). Positive = predicted stable.\n\n| method | true positive (stable, stood) | false positive (stable, fell) | true negative (falls, fell) | false negative (falls, stood) | not applicable |\n|---|---|---|---|---|---|\n",
        cases.len(),
        outcomes
            .iter()
            .map(|o| format!("{} {}", o.cases.len(), o.name))
            .collect::<Vec<_>>()
            .join(", ")
    );
    let mut csv = String::from(
        "method,true_positive,false_positive,true_negative,false_negative,not_applicable\n",
    );
    let mut rows = Vec::new();
    for (m, c) in &counts {
        let _ = writeln!(
            md,
            "| {m} | {} | {} | {} | {} | {} |",
            c.true_stable, c.false_stable, c.true_falls, c.false_falls, c.not_applicable
        );
        let _ = writeln!(
            csv,
            "{m},{},{},{},{},{}",
            c.true_stable, c.false_stable, c.true_falls, c.false_falls, c.not_applicable
        );
        rows.push(serde_json::json!({"method": m, "true_positive": c.true_stable, "false_positive": c.false_stable,
            "true_negative": c.true_falls, "false_negative": c.false_falls, "not_applicable": c.not_applicable}));
    }
    let falses: Vec<String> = cases
        .iter()
        .filter(|case| case.fell)
        .filter_map(|case| {
            let methods: Vec<&str> = case
                .verdicts
                .iter()
                .filter(|(_, v)| *v == Verdict::Stable)
                .map(|(m, _)| *m)
                .collect();
            (!methods.is_empty()).then(|| {
                format!(
                    "- {} ({}): {}",
                    case.label,
                    case.experiment,
                    methods.join(", ")
                )
            })
        })
        .collect();
    md.push_str("\nFalse positives (predicted stable, the simulated robot fell):\n\n");
    if falses.is_empty() {
        md.push_str("- none\n");
    } else {
        md.push_str(&falses.join("\n"));
        md.push('\n');
    }
    let plot = plot::confusion_svg(&counts);
    Outcome {
        name: "confusion",
        title: "Every method against physics (confusion tables)".into(),
        markdown: md,
        csv,
        svg: plot,
        json: serde_json::json!({"cases": cases.len(), "methods": rows, "false_positives": falses}),
        cases: Vec::new(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn confusion_counts_each_verdict_against_the_outcome() {
        let case = |fell, v| Case {
            experiment: "t",
            label: String::new(),
            fell,
            verdicts: vec![("m", v)],
        };
        let c = confusion_counts(&[
            case(false, Verdict::Stable),
            case(true, Verdict::Stable),
            case(true, Verdict::Falls),
            case(false, Verdict::Falls),
            case(false, Verdict::Falls),
            case(true, Verdict::NotApplicable),
        ]);
        assert_eq!(
            c,
            vec![(
                "m",
                Confusion {
                    true_stable: 1,
                    false_stable: 1,
                    true_falls: 1,
                    false_falls: 2,
                    not_applicable: 1
                }
            )]
        );
    }

    #[test]
    fn unknown_names_and_bad_jobs_are_refused_by_name() {
        let opts = Options {
            jobs: 1,
            quick: true,
        };
        let e = run("ladder-foo", &opts, &Quiet).unwrap_err().to_string();
        assert!(
            e.contains("'ladder-foo'") && e.contains("static-bounds"),
            "{e}"
        );
        let e = run("static-bounds", &Options { jobs: 0, ..opts }, &Quiet)
            .unwrap_err()
            .to_string();
        assert!(e.contains("--jobs 0") && e.contains("1-256"), "{e}");
    }
}
