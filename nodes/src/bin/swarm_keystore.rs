//! Makes an SROS2-style DDS Security keystore for the swarm (see `coverage_nodes::keystore`).

use clap::{Parser, Subcommand};
use coverage_nodes::keystore::{grants, Keystore, Period, Role};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser, Debug)]
#[command(
    name = "swarm_keystore",
    about = "DDS Security keystore for coverage-swarm: a CA, governance, and one enclave per node with \
             least-privilege permissions (uses the openssl command)"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand, Debug)]
#[allow(clippy::enum_variant_names)] // the verbs of `ros2 security create_keystore / create_enclave`
enum Cmd {
    /// The CA and the signed governance (as `ros2 security create_keystore`).
    CreateKeystore {
        keystore: PathBuf,
        /// Validity of the CA certificate, in days from now.
        #[arg(long, default_value_t = 3650)]
        days: i64,
    },
    /// One enclave (as `ros2 security create_enclave`); its permissions follow from its name
    /// (/task_allocator, /swarm_sim, /swarm_viz, /operator, /region_J/density_server,
    /// /robot_N/coverage_controller).
    CreateEnclave {
        keystore: PathBuf,
        enclave: String,
        /// Robots of the swarm (the sim's, viz's and density servers' per-robot topics).
        #[arg(long, value_name = "N")]
        robots: usize,
        /// Regions of the swarm (ℓ).
        #[arg(long, value_name = "L")]
        regions: usize,
        /// Validity of the certificate and permissions, in days from `--start-days`.
        #[arg(long, default_value_t = 3650)]
        days: i64,
        /// Start of the validity, in days from now (negative: in the past).
        #[arg(long, default_value_t = 0, allow_hyphen_values = true)]
        start_days: i64,
    },
    /// The keystore (if absent) and every enclave of a swarm of N robots and L regions, plus /operator.
    CreateSwarm {
        keystore: PathBuf,
        #[arg(long, value_name = "N")]
        robots: usize,
        #[arg(long, value_name = "L")]
        regions: usize,
        #[arg(long, default_value_t = 3650)]
        days: i64,
    },
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("swarm_keystore: error: {e:#}");
            ExitCode::from(2)
        }
    }
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.cmd {
        Cmd::CreateKeystore { keystore, days } => {
            Keystore::new(&keystore).create(Period { start_days: 0, days })?;
            println!("keystore {}", keystore.display());
        }
        Cmd::CreateEnclave { keystore, enclave, robots, regions, days, start_days } => {
            let Some(role) = Role::from_enclave(&enclave) else {
                anyhow::bail!(
                    "enclave '{enclave}': not a node of the swarm (/task_allocator, /swarm_sim, /swarm_viz, /operator, \
                     /region_J/density_server, /robot_N/coverage_controller)"
                );
            };
            let p = Period { start_days, days };
            let d = Keystore::new(&keystore).create_enclave(&enclave, &grants(&role, robots, regions), p, p)?;
            println!("enclave {enclave}: {}", d.display());
        }
        Cmd::CreateSwarm { keystore, robots, regions, days } => {
            let names = Keystore::new(&keystore).create_swarm(robots, regions, Period { start_days: 0, days })?;
            println!("keystore {}: {} enclaves ({})", keystore.display(), names.len(), names.join(", "));
        }
    }
    Ok(())
}
