//! The climbing success map (issue 17, thesis Fig. 5.3): every ladder of a grid climbed under
//! physics in lock-step, gate on and gate off, each result a JSON file of its own so that a sweep
//! that stops (a crash, Ctrl-C, a node of a cluster lost) goes on where it stopped, and so that
//! runs made elsewhere (GNU parallel over ssh, a Slurm job array: [`parallel_command`],
//! [`slurm_script`]) merge into the same map.

use std::path::{Path, PathBuf};

use hubo_model::Scene;
use serde::Deserialize;
use serde_json::json;

use crate::climbing::{self, Run};
use crate::plot::{MapCell, MapPanel, map_svg};
use crate::{Outcome, Progress, parallel};

/// Primitives that mount the ladder (placeHands, placeLFoot, placeRFoot).
pub const MOUNT: usize = 3;

/// The thesis's planner on the stock Hubo+ (§5.2.2, 756 ladders): fully solved (all 7
/// primitives), and mounted (the first 3), %.
pub const THESIS_SOLVED: f64 = 15.48;
/// See [`THESIS_SOLVED`].
pub const THESIS_MOUNTED: f64 = 25.30;

/// The folder of one gate setting's results inside a results folder.
pub fn folder(results: &Path, gate: bool) -> PathBuf {
    results.join(if gate { "gate-on" } else { "gate-off" })
}

/// One ladder's result, as read back from its file (the fields of [`climbing::report`] the map
/// needs).
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct Entry {
    /// The ladder.
    pub ladder: LadderKey,
    /// Whether the gate decided.
    pub gate: bool,
    /// Primitives in the climb.
    pub primitives: usize,
    /// Primitives completed under physics.
    pub completed: usize,
    /// All done and not fallen.
    pub climbed: bool,
    /// The robot fell.
    pub fell: bool,
    /// How it ended (climbed, fell, gate refused, watch stopped, no plan, time limit).
    pub ended: String,
    /// Simulated time, s.
    pub time_s: f64,
}

/// A ladder's two swept values.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
pub struct LadderKey {
    /// Degrees.
    pub incline_deg: f64,
    /// m.
    pub rung_spacing: f64,
}

/// Climbs every ladder of `ladders` (file stem, scene) that has no result in `results` yet,
/// `jobs` at a time, and writes each result as `STEM.json` (whole or not at all: written beside
/// and renamed). Returns how many it ran.
pub fn sweep(
    ladders: &[(String, Scene)],
    results: &Path,
    gate: bool,
    rungs: u32,
    jobs: usize,
    progress: &dyn Progress,
) -> Result<usize, String> {
    let dir = folder(results, gate);
    std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let todo: Vec<&(String, Scene)> = ladders
        .iter()
        .filter(|(stem, _)| !dir.join(format!("{stem}.json")).exists())
        .collect();
    progress.add(todo.len() as u64);
    parallel(jobs, &todo, |(stem, scene)| {
        let mut run = Run::new(scene.clone(), rungs);
        run.exec.gate = gate;
        let c = climbing::climb(&run, None, &mut |_| {})?;
        let file = dir.join(format!("{stem}.json"));
        let part = dir.join(format!("{stem}.json.part"));
        std::fs::write(&part, climbing::report(&run, &c).to_string())
            .and_then(|()| std::fs::rename(&part, &file))
            .map_err(|e| format!("{}: {e}", file.display()))?;
        progress.done();
        Ok(())
    })?;
    Ok(todo.len())
}

/// Every result in `dir` (one gate setting's folder), by file name; a file that does not read is
/// an error naming it (a sweep never leaves half a file).
pub fn read(dir: &Path) -> Result<Vec<Entry>, String> {
    let Ok(list) = std::fs::read_dir(dir) else {
        return Ok(Vec::new());
    };
    let mut files: Vec<PathBuf> = list
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .collect();
    files.sort();
    files
        .iter()
        .map(|f| {
            let text = std::fs::read_to_string(f).map_err(|e| format!("{}: {e}", f.display()))?;
            serde_json::from_str(&text).map_err(|e| format!("{}: {e}", f.display()))
        })
        .collect()
}

fn percent(n: usize, of: usize) -> f64 {
    if of == 0 {
        0.0
    } else {
        100.0 * n as f64 / of as f64
    }
}

/// The map of the results with the gate on and off (either may be empty): a picture of primitives
/// completed per ladder, the table beside the thesis's, CSV and JSON.
pub fn outcome(on: &[Entry], off: &[Entry]) -> Outcome {
    let panel = |entries: &[Entry], title: &'static str| MapPanel {
        x_label: title,
        y_label: "rung spacing, cm",
        cells: entries
            .iter()
            .map(|e| MapCell {
                x: e.ladder.incline_deg,
                y: (e.ladder.rung_spacing * 100.0).round(),
                ok: e.climbed,
                label: if e.fell {
                    format!("{}F", e.completed)
                } else {
                    e.completed.to_string()
                },
            })
            .collect(),
        ..MapPanel::default()
    };
    let mut panels = Vec::new();
    if !on.is_empty() {
        panels.push(panel(on, "incline, degrees (gate on)"));
    }
    if !off.is_empty() {
        panels.push(panel(off, "incline, degrees (gate off)"));
    }
    let svg = map_svg(
        "Ladders climbed under physics: primitives completed (F: fell); green: mounted and climbed",
        &panels,
    );
    let count = |v: &[Entry], f: &dyn Fn(&Entry) -> bool| v.iter().filter(|e| f(e)).count();
    let row = |name: &str, v: &[Entry]| {
        let n = v.len();
        let climbed = count(v, &|e| e.climbed);
        let mounted = count(v, &|e| e.completed >= MOUNT && !e.fell);
        let fell = count(v, &|e| e.fell);
        let refused = count(v, &|e| e.ended == "gate refused");
        let no_plan = count(v, &|e| e.ended == "no plan");
        format!(
            "| {name} | {n} | {climbed} ({:.1} %) | {mounted} ({:.1} %) | {fell} | {refused} | {no_plan} |\n",
            percent(climbed, n),
            percent(mounted, n)
        )
    };
    let mut md = String::from(
        "| | ladders | fully climbed (7 primitives) | mounted (first 3) | fell | gate refused | no plan |\n|---|---|---|---|---|---|---|\n",
    );
    md.push_str(&format!(
        "| thesis: planner, stock Hubo+ (kinematic) | 756 | {THESIS_SOLVED} % | {THESIS_MOUNTED} % | | | |\n"
    ));
    if !on.is_empty() {
        md.push_str(&row("ours, gate on (physics)", on));
    }
    if !off.is_empty() {
        md.push_str(&row("ours, gate off (physics)", off));
    }
    // The gate's worth: per ladder in both sweeps.
    let mut prevented = 0;
    let mut false_refusals = 0;
    let mut both = 0;
    for a in on {
        if let Some(b) = off.iter().find(|b| b.ladder == a.ladder) {
            both += 1;
            if a.ended == "gate refused" && b.fell {
                prevented += 1;
            }
            if a.ended == "gate refused" && b.climbed {
                false_refusals += 1;
            }
        }
    }
    let falls_after_go = count(on, &|e| e.fell);
    md.push_str(&format!(
        "\nOf {both} ladders run both ways: the gate refused a change on {prevented} where the robot fell without it (falls prevented), and on {false_refusals} that were climbed without it (its false refusals). Falls with the gate on (after changes it allowed): {falls_after_go}.\n"
    ));
    let mut csv = String::from(
        "gate,incline_deg,rung_spacing_m,primitives,completed,climbed,fell,ended,time_s\n",
    );
    for e in on.iter().chain(off) {
        csv.push_str(&format!(
            "{},{},{},{},{},{},{},{},{:.2}\n",
            if e.gate { "on" } else { "off" },
            e.ladder.incline_deg,
            e.ladder.rung_spacing,
            e.primitives,
            e.completed,
            e.climbed,
            e.fell,
            e.ended,
            e.time_s
        ));
    }
    let json = json!({
        "gate_on": {"ladders": on.len(), "climbed": count(on, &|e| e.climbed), "fell": falls_after_go},
        "gate_off": {"ladders": off.len(), "climbed": count(off, &|e| e.climbed), "fell": count(off, &|e| e.fell)},
        "falls_prevented": prevented,
        "false_refusals": false_refusals,
        "thesis": {"solved_percent": THESIS_SOLVED, "mounted_percent": THESIS_MOUNTED, "ladders": 756},
    });
    Outcome {
        name: "climb-map",
        title: "Ladder climbing under physics, every ladder of the grid (Fig. 5.3)".into(),
        markdown: md,
        csv,
        svg,
        json,
        cases: Vec::new(),
    }
}

/// A GNU parallel command line that runs the same sweep over ssh on the hosts of `hosts`: each
/// ladder file of `grid` is sent, climbed by `hubo climb --lockstep`, and its result returned into
/// `results`; `--joblog` with `--resume` makes a rerun go on where one stopped.
pub fn parallel_command(grid: &Path, results: &Path, gate: bool, rungs: u32) -> String {
    let dir = folder(results, gate);
    let on = if gate { "on" } else { "off" };
    format!(
        "mkdir -p {dir} && parallel --sshloginfile hosts.txt --joblog {dir}/joblog --resume --transferfile {{}} --return {dir}/{{/.}}.json --cleanup \\\n  'mkdir -p {dir}; hubo climb --lockstep --ladder {{}} --rungs {rungs} --gate {on} --json > {dir}/{{/.}}.json; [ $? -le 1 ]' \\\n  ::: {grid}/*.toml\n",
        dir = dir.display(),
        grid = grid.display(),
    )
}

/// A Slurm job-array script for the same sweep: one array task per ladder file of `grid`
/// (`count` of them) climbing it with each gate setting of `gates`, each climb skipped if its
/// result exists (a resubmitted array resumes).
pub fn slurm_script(
    grid: &Path,
    results: &Path,
    gates: &[bool],
    rungs: u32,
    count: usize,
) -> String {
    let dirs: Vec<String> = gates
        .iter()
        .map(|g| folder(results, *g).display().to_string())
        .collect();
    let mut climbs = String::new();
    for (gate, dir) in gates.iter().zip(&dirs) {
        let on = if *gate { "on" } else { "off" };
        climbs.push_str(&format!(
            "out={dir}/$(basename \"$f\" .toml).json
if [ ! -s \"$out\" ]; then
  hubo climb --lockstep --ladder \"$f\" --rungs {rungs} --gate {on} --json > \"$out.part\"
  [ $? -le 1 ] && mv \"$out.part\" \"$out\"
fi
"
        ));
    }
    format!(
        "#!/bin/bash
# The climbing sweep as a Slurm job array, one ladder per task: `mkdir -p {logs}` (Slurm
# writes the logs there), then `sbatch` this file; submit it again to resume.
# Each climb exits 0 (climbed) or 1 (a result all the same: refused, fell, no plan); 2 is an error.
#SBATCH --job-name=hubo-climb
#SBATCH --array=0-{last}
#SBATCH --cpus-per-task=1
#SBATCH --time=00:15:00
#SBATCH --output={logs}/slurm-%A_%a.log
set -u
files=({grid}/*.toml)
f=${{files[$SLURM_ARRAY_TASK_ID]}}
mkdir -p {all}
{climbs}",
        last = count.saturating_sub(1),
        logs = results.display(),
        all = dirs.join(" "),
        grid = grid.display(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn entry(incline: f64, gate: bool, completed: usize, fell: bool, ended: &str) -> Entry {
        Entry {
            ladder: LadderKey {
                incline_deg: incline,
                rung_spacing: 0.2,
            },
            gate,
            primitives: 7,
            completed,
            climbed: completed == 7 && !fell,
            fell,
            ended: ended.into(),
            time_s: 40.0,
        }
    }

    #[test]
    fn the_gate_is_credited_with_a_fall_it_prevented_and_charged_with_a_climb_it_refused() {
        let on = [
            entry(70.0, true, 7, false, "climbed"),
            entry(71.0, true, 2, false, "gate refused"),
            entry(72.0, true, 2, false, "gate refused"),
        ];
        let off = [
            entry(70.0, false, 7, false, "climbed"),
            entry(71.0, false, 7, true, "fell"),
            entry(72.0, false, 7, false, "climbed"),
        ];
        let o = outcome(&on, &off);
        assert_eq!(o.json["falls_prevented"], 1, "{}", o.json);
        assert_eq!(o.json["false_refusals"], 1, "{}", o.json);
        assert!(
            o.markdown
                .contains("| ours, gate on (physics) | 3 | 1 (33.3 %)"),
            "{}",
            o.markdown
        );
        assert_eq!(o.csv.lines().count(), 7);
    }

    #[test]
    fn the_scripts_resume_and_name_every_ladder_file() {
        let (g, r) = (Path::new("ladders"), Path::new("results"));
        let p = parallel_command(g, r, true, 1);
        assert!(
            p.contains("--resume") && p.contains("::: ladders/*.toml"),
            "{p}"
        );
        assert!(
            p.contains("--gate on") && p.contains("results/gate-on/{/.}.json"),
            "{p}"
        );
        let s = slurm_script(g, r, &[true, false], 1, 336);
        assert!(s.contains("#SBATCH --array=0-335"), "{s}");
        assert!(s.contains("--gate on") && s.contains("--gate off"), "{s}");
        assert!(s.contains("if [ ! -s \"$out\" ]; then"), "{s}");
    }
}
