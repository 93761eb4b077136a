//! `agv plan`: the planner (`agv-planner`) on benchmark maps.

use std::path::PathBuf;
use std::process::ExitCode;

use agv_planner::movingai::{load_movingai, run_movingai};
use clap::Subcommand;
use serde_json::Value;

use crate::output::{EXIT_FAILURE, Failure, Out, finish};

#[derive(Debug, Subcommand)]
pub(crate) enum PlanCommand {
    /// Solve every scenario of a MovingAI grid benchmark with D* Lite and print one JSON
    /// summary: scenarios run, solved, optimal (cost equal to the file's optimal length
    /// within 1e-4), the largest |cost - optimal length|, the median time and expansions of
    /// one search, and every scenario not solved optimally with the reason.
    ///
    /// The graph is the benchmark's: 8-connected, cost 1 and sqrt(2), no corner cutting.
    /// The times are wall-clock and depend on the build (use a release build for figures).
    ///
    /// Exit code: 0 if every scenario run was solved optimally; 1 if some were not (the
    /// summary is printed all the same); 2 if a file cannot be read or is malformed (file,
    /// line and field are named).
    #[command(
        after_help = "Example:\n  agv plan movingai --map maze-32-32-2.map --scen maze-32-32-2-random-1.scen --limit 100"
    )]
    Movingai(MovingaiArgs),
}

/// Arguments of `agv plan movingai`.
#[derive(Debug, clap::Args)]
pub(crate) struct MovingaiArgs {
    /// The map (`.map`: `type octile`, `height`, `width`, `map`, then the rows).
    #[arg(long, value_name = "FILE")]
    map: PathBuf,
    /// The scenarios (`.scen`, `version 1`).
    #[arg(long, value_name = "FILE")]
    scen: PathBuf,
    /// Run only the first N scenarios.
    #[arg(long, value_name = "N")]
    limit: Option<usize>,
}

/// Runs one `agv plan` subcommand.
pub(crate) fn run(command: &PlanCommand) -> ExitCode {
    match command {
        PlanCommand::Movingai(args) => finish("agv plan movingai", movingai(args)),
    }
}

fn movingai(args: &MovingaiArgs) -> Result<ExitCode, Failure> {
    // Every load error is about the input files (unreadable or malformed).
    let (map, scenarios) = load_movingai(&args.map, &args.scen).map_err(Failure::bad_input)?;
    let summary = run_movingai(&map, &scenarios, args.limit);
    // The scenarios name the map they were made for; a different file is probably a
    // mistake (the runner only checks the size).
    let file_name = args.map.file_name().and_then(|n| n.to_str()).unwrap_or("");
    let run = scenarios.iter().take(summary.scenarios);
    let other: Vec<&str> = run
        .filter(|s| s.map != file_name)
        .map(|s| s.map.as_str())
        .collect();
    let mut json = serde_json::Map::new();
    json.insert("map".into(), args.map.display().to_string().into());
    json.insert("scen".into(), args.scen.display().to_string().into());
    match serde_json::to_value(&summary) {
        Ok(Value::Object(fields)) => json.extend(fields),
        Ok(other) => {
            json.insert("summary".into(), other);
        }
        Err(e) => return Err(Failure::other(format!("cannot build the summary: {e}"))),
    }
    let mut out = Out::stdout();
    out.json(&Value::Object(json))?;
    out.flush()?;
    if let Some(first) = other.first() {
        eprintln!(
            "agv plan movingai: warning: {} of {} scenarios name another map than {file_name} ({first})",
            other.len(),
            summary.scenarios
        );
    }
    let not_optimal = summary.scenarios.saturating_sub(summary.optimal);
    if not_optimal == 0 {
        return Ok(ExitCode::SUCCESS);
    }
    eprintln!(
        "agv plan movingai: {not_optimal} of {} scenarios not solved optimally (see `failures`)",
        summary.scenarios
    );
    Ok(ExitCode::from(EXIT_FAILURE))
}
