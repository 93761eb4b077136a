//! `agv`: the one command-line front end of the AGV stack.
//!
//! Each subcommand is a thin shell over library code and lives in its own module; this file
//! only parses the command line and dispatches. Errors are one line on stderr, and the exit
//! code says what kind of failure it was (2: bad input or configuration, 1: anything else).

#![cfg_attr(
    not(test),
    warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]
use std::process::ExitCode;

use clap::error::ErrorKind;
use clap::{Parser, Subcommand};

mod bench;
mod config;
mod decode;
mod demo;
mod faults;
mod goal;
mod map;
mod output;
mod plan;
mod replay;
mod replay_recording;
mod run;

/// The AGV stack's command-line front end.
#[derive(Debug, Parser)]
#[command(name = "agv", version, about, propagate_version = true)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Check and show vehicle configuration files.
    #[command(subcommand)]
    Config(config::ConfigCommand),
    /// Run the paper's experiment against the simulator and report: goal, positioning
    /// (encoder, SLAM, NAV200) and tracking errors against the ground truth, latency, plots,
    /// a recording that opens in Foxglove.
    Demo(demo::DemoArgs),
    /// The fault campaign: `agv demo` with each process killed, under CPU load; kill and
    /// restart cycles with what they leave in shared memory.
    #[command(subcommand)]
    Faults(faults::FaultsCommand),
    /// Latency benchmarks (they report figures, they assert nothing).
    #[command(subcommand)]
    Bench(bench::BenchCommand),
    /// Decode device captures: a laser scanner TCP stream, a CAN bus log.
    #[command(subcommand)]
    Decode(decode::DecodeCommand),
    /// Replay a demo's recording through the estimator, planner and controller nodes
    /// (`agv replay RECORDING.mcap`); replay text logs through the estimator; convert
    /// datasets to the log format.
    Replay(replay::ReplayArgs),
    /// Run the path planner on benchmark maps.
    #[command(subcommand)]
    Plan(plan::PlanCommand),
    /// Start a process set (deploy/profiles/NAME.toml), supervise it, stop it on Ctrl-C.
    Run(run::RunArgs),
    /// Show each process of the running set: state, restarts, age of its last sample.
    Status(run::StatusArgs),
    /// Send a navigation goal to the running set (over the shared memory); with --wait,
    /// follow it until it is reached or fails.
    Goal(goal::GoalArgs),
    /// Cancel the goal in force: the vehicle stops where it is.
    Cancel(goal::CancelArgs),
    /// The running estimator's landmark map: `agv map save` writes it now.
    #[command(subcommand)]
    Map(map::MapCommand),
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => return usage_error(&e),
    };
    match &cli.command {
        Command::Config(command) => config::run(command),
        Command::Demo(args) => demo::run(args),
        Command::Faults(command) => faults::run(command),
        Command::Bench(command) => bench::run(command),
        Command::Decode(command) => decode::run(command),
        Command::Replay(args) => replay::run(args),
        Command::Plan(command) => plan::run(command),
        Command::Run(args) => run::run(args),
        Command::Status(args) => run::status(args),
        Command::Goal(args) => goal::goal(args),
        Command::Cancel(args) => goal::cancel(args),
        Command::Map(command) => map::run(command),
    }
}

/// Help and version go to stdout as clap prints them; a usage error becomes one line on
/// stderr (clap's message without the usage block) and exit code 2.
fn usage_error(e: &clap::Error) -> ExitCode {
    match e.kind() {
        ErrorKind::DisplayHelp
        | ErrorKind::DisplayVersion
        | ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand => e.exit(),
        _ => {
            let text = e.render().to_string();
            let message = text
                .lines()
                .take_while(|l| !l.starts_with("Usage:") && !l.starts_with("For more information"))
                .map(str::trim)
                .filter(|l| !l.is_empty())
                .collect::<Vec<_>>()
                .join(" ");
            let message = message.strip_prefix("error: ").unwrap_or(&message);
            eprintln!("agv: {message} (see --help)");
            ExitCode::from(output::EXIT_BAD_INPUT)
        }
    }
}
