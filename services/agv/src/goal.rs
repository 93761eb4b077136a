//! `agv goal X Y THETA [--wait]` and `agv cancel`: a navigation goal for the running process
//! set, over the shared memory (no broker needed); the logic is `agv_launcher::goal`'s.

use std::process::ExitCode;

use clap::Args;

use crate::output::{EXIT_BAD_INPUT, EXIT_FAILURE};

/// `agv goal`.
#[derive(Debug, Args)]
pub struct GoalArgs {
    /// Goal x, m, world frame.
    #[arg(allow_negative_numbers = true)]
    x: f64,
    /// Goal y, m, world frame.
    #[arg(allow_negative_numbers = true)]
    y: f64,
    /// Goal heading, rad, world frame.
    #[arg(allow_negative_numbers = true)]
    theta: f64,
    /// Follow it until the controller reports it reached (exit 0) or the planner gives up
    /// (exit 1), printing the progress every second.
    #[arg(long)]
    wait: bool,
    /// With --wait: give up after this long, s.
    #[arg(long, default_value_t = 300.0)]
    timeout: f64,
    /// Position tolerance written in the goal, m (the controller uses its configured one).
    #[arg(long, default_value_t = 0.03)]
    position_tolerance: f64,
    /// Heading tolerance written in the goal, rad.
    #[arg(long, default_value_t = 0.05)]
    heading_tolerance: f64,
    /// IPC domain of the process set (default: the default domain, or AGV_IPC_DOMAIN).
    #[arg(long, env = "AGV_IPC_DOMAIN")]
    domain: Option<String>,
}

/// `agv cancel`.
#[derive(Debug, Args)]
pub struct CancelArgs {
    /// IPC domain of the process set (default: the default domain, or AGV_IPC_DOMAIN).
    #[arg(long, env = "AGV_IPC_DOMAIN")]
    domain: Option<String>,
}

/// Runs `agv goal`.
pub fn goal(args: &GoalArgs) -> ExitCode {
    if ![args.x, args.y, args.theta].iter().all(|v| v.is_finite()) {
        eprintln!("agv goal: X, Y and THETA must be finite numbers");
        return ExitCode::from(EXIT_BAD_INPUT);
    }
    let mut out = std::io::stdout();
    match agv_launcher::goal::send_goal(
        args.domain.as_deref(),
        (args.x, args.y, args.theta),
        (args.position_tolerance, args.heading_tolerance),
        args.wait,
        args.timeout,
        &mut out,
    ) {
        Ok(_) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("agv goal: {e}");
            ExitCode::from(EXIT_FAILURE)
        }
    }
}

/// Runs `agv cancel`.
pub fn cancel(args: &CancelArgs) -> ExitCode {
    match agv_launcher::goal::cancel(args.domain.as_deref(), &mut std::io::stdout()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("agv cancel: {e}");
            ExitCode::from(EXIT_FAILURE)
        }
    }
}
