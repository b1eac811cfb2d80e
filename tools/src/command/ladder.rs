//! `hubo ladder grid`: the thesis's grid of ladders (§5.2.2) as scene files.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use hubo_model::ladder_grid::{GridSpec, Steps, ladder_grid};
use serde_json::json;

/// `hubo ladder grid [--out DIR] [--inclines A:B:S] [--spacings A:B:S] ...`
#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(subcommand)]
    what: What,
}

#[derive(clap::Subcommand, Debug)]
enum What {
    /// Write one scene file per ladder of a grid of inclines × rung spacings, and ladders.csv.
    #[command(
        after_help = "The thesis (§5.2.2, Fig. 5.3) swept inclines of 70-90° by 1° and rung spacings of 20-35 cm by\n\
1 cm: 21 × 16 = 336 ladders, the default here. (It counts 756 ladders in its results and does\n\
not say which grid made them.) Each file is a scene for `hubod --backend sim --scene FILE`: the\n\
ladder's foot 0.4 m ahead of the origin, 4 cm rungs, stringers 0.65 m apart, and the robot\n\
standing with its soles 15 cm before it, where `hubo climb` starts.\n\
\n\
Example: hubo ladder grid --out ladders; hubo ladder grid --inclines 80:90:5 --spacings 0.25:0.25:1"
    )]
    Grid {
        /// Where the files go.
        #[arg(long, value_name = "DIR", default_value = "ladders")]
        out: PathBuf,
        /// Inclines from the floor, degrees: FROM:TO:STEP.
        #[arg(long, value_name = "A:B:S", default_value = "70:90:1", value_parser = steps)]
        inclines: Steps,
        /// Rung spacings along the ladder, m: FROM:TO:STEP.
        #[arg(long, value_name = "A:B:S", default_value = "0.20:0.35:0.01", value_parser = steps)]
        spacings: Steps,
        /// The ladder's friction (the thesis: 0.4 for planning, 2.0 for rubber pads in simulation).
        #[arg(long, default_value_t = 2.0, value_name = "MU")]
        friction: f64,
        /// Rungs per ladder.
        #[arg(long, default_value_t = 10, value_name = "N")]
        rungs: u32,
        /// Print what was written as one JSON object.
        #[arg(long)]
        json: bool,
    },
}

/// `FROM:TO:STEP` as numbers (the range itself is checked by the grid, which names it).
fn steps(text: &str) -> Result<Steps, String> {
    let v: Vec<f64> = text
        .split(':')
        .map(|p| p.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|e| format!("'{text}': {e} (expected FROM:TO:STEP, e.g. 70:90:1)"))?;
    match v[..] {
        [from, to, step] => Ok(Steps { from, to, step }),
        _ => Err(format!(
            "'{text}': expected three numbers FROM:TO:STEP, e.g. 70:90:1"
        )),
    }
}

/// Runs `hubo ladder`.
pub fn run(args: Args) -> Result<ExitCode> {
    let What::Grid {
        out,
        inclines,
        spacings,
        friction,
        rungs,
        json,
    } = args.what;
    let grid = ladder_grid(&GridSpec {
        inclines_deg: inclines,
        spacings,
        friction,
        rungs,
    })?;
    std::fs::create_dir_all(&out)
        .with_context(|| format!("--out {}: cannot create it", out.display()))?;
    let mut csv = String::from("file,incline_deg,rung_spacing_m\n");
    for g in &grid {
        let path = out.join(&g.file);
        std::fs::write(&path, g.toml()).with_context(|| format!("writing {}", path.display()))?;
        csv.push_str(&format!("{},{},{}\n", g.file, g.incline_deg, g.spacing));
    }
    let index = out.join("ladders.csv");
    std::fs::write(&index, csv).with_context(|| format!("writing {}", index.display()))?;
    if json {
        println!(
            "{}",
            json!({
                "dir": out.display().to_string(),
                "count": grid.len(),
                "index": index.display().to_string(),
                "ladders": grid.iter().map(|g| json!({"file": g.file, "incline_deg": g.incline_deg,
                    "rung_spacing_m": g.spacing})).collect::<Vec<_>>(),
            })
        );
    } else {
        println!(
            "wrote {} ladder scenes and ladders.csv into {}",
            grid.len(),
            out.display()
        );
    }
    Ok(ExitCode::SUCCESS)
}
