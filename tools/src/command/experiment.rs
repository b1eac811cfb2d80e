//! `hubo experiment NAME`: one of the thesis's experiments rerun in the simulator
//! (`hubo_experiments`), in lock-step, its runs in parallel, writing NAME.md, .csv, .svg and .json
//! into `--out`.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context, Result};
use hubo_experiments::{Options, Outcome, Progress};
use indicatif::{ProgressBar, ProgressStyle};

/// The experiments `hubo experiment` knows, and "all".
fn names() -> Vec<&'static str> {
    let mut v = hubo_experiments::NAMES.to_vec();
    v.push("all");
    v
}

#[derive(clap::Args, Debug)]
#[command(
    after_help = "Experiments (EXPERIMENTS.md has their results and the reasons ours differ from the thesis's):
  static-bounds  Table 3.6: each joint pair turned slowly until the simulated robot tips, beside the model's bound
  zmp-lean       Fig. 6.5 / Table 6.2: forward lean, arms swung until it falls; each method's predicted limit
  ladder-four-point  Tables 6.3-6.4: four-point poses on a vertical ladder, the grip bisected to barely hold;
                 the force scales each method needs
  ladder-distance  Figs. 6.9-6.10: torso distance x finger torque, each held 20 s; where the grip fails and
                 what each method (exact, Minkowski depth 1-4) predicted
  walk-map       issue 16: flat walks over step length x period and stair climbs over rise x period:
                 which end standing, how far they got, the fastest
  walk-feedback  issue 16: walks with the stabilizer on and off, with model errors the walker does not know
  walk-push      issue 16: the largest push on the torso survived, standing and walking, stabilized and not
  all            every experiment above but the walks, then one confusion table per stability method over
                 every simulated case

Every run is its own simulator in lock-step: the same command gives the same numbers."
)]
pub struct Args {
    /// Which experiment.
    #[arg(value_parser = clap::builder::PossibleValuesParser::new(names()))]
    name: String,
    /// Runs at once, each with its own simulator [default: every core].
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u16).range(1..=256))]
    jobs: Option<u16>,
    /// A few cases of each experiment (what the CI tests run).
    #[arg(long)]
    quick: bool,
    /// Where NAME.md, NAME.csv, NAME.svg and NAME.json go.
    #[arg(long, value_name = "DIR", default_value = "experiment-results")]
    out: PathBuf,
    /// Print the results as one JSON object instead of the tables.
    #[arg(long)]
    json: bool,
}

/// A progress bar on stderr (hidden when stderr is not a terminal).
pub(crate) struct Bar(pub(crate) ProgressBar);

impl Progress for Bar {
    fn add(&self, runs: u64) {
        self.0.inc_length(runs);
    }
    fn done(&self) {
        self.0.inc(1);
    }
}

pub(crate) fn write(out: &std::path::Path, o: &Outcome, header: &str) -> Result<Vec<PathBuf>> {
    let files = [
        (
            "md",
            format!("## {}\n\n{header}\n\n{}", o.title, o.markdown),
        ),
        ("csv", o.csv.clone()),
        ("svg", o.svg.clone()),
        ("json", format!("{:#}\n", o.json)),
    ];
    let mut paths = Vec::new();
    for (ext, text) in files {
        let p = out.join(format!("{}.{ext}", o.name));
        std::fs::write(&p, text).with_context(|| format!("writing {}", p.display()))?;
        paths.push(p);
    }
    Ok(paths)
}

/// A progress bar of runs on stderr, `prefix` before it.
pub(crate) fn progress_bar(prefix: &str) -> ProgressBar {
    let bar = ProgressBar::new(0);
    bar.set_style(
        ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} runs, {elapsed} (eta {eta})")
            .expect("a valid template")
            .progress_chars("=> "),
    );
    bar.set_prefix(prefix.to_owned());
    bar
}

/// Runs `hubo experiment`.
pub fn run(args: Args) -> Result<ExitCode> {
    let jobs = args.jobs.map_or_else(
        || std::thread::available_parallelism().map_or(1, |n| n.get()),
        usize::from,
    );
    let opts = Options {
        jobs,
        quick: args.quick,
    };
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("--out {}: cannot create it", args.out.display()))?;
    let bar = progress_bar(&args.name);
    let started = Instant::now();
    let outcomes = hubo_experiments::run(&args.name, &opts, &Bar(bar.clone()))?;
    bar.finish_and_clear();
    let seconds = started.elapsed().as_secs_f64();
    let command = format!(
        "hubo experiment {}{} --jobs {jobs}",
        args.name,
        if args.quick { " --quick" } else { "" }
    );
    let header = format!("`{command}`: {seconds:.0} s on {jobs} threads.");
    let mut written = Vec::new();
    for o in &outcomes {
        written.extend(write(&args.out, o, &header)?);
    }
    if args.json {
        let all: serde_json::Map<String, serde_json::Value> = outcomes
            .iter()
            .map(|o| (o.name.to_string(), o.json.clone()))
            .collect();
        println!(
            "{}",
            serde_json::json!({"command": command, "seconds": seconds, "jobs": jobs, "results": all,
                "files": written.iter().map(|p| p.display().to_string()).collect::<Vec<_>>()})
        );
    } else {
        for o in &outcomes {
            println!("## {}\n\n{}", o.title, o.markdown);
        }
        println!("{header}");
        for p in &written {
            println!("wrote {}", p.display());
        }
    }
    Ok(ExitCode::SUCCESS)
}
