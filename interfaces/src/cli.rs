//! The command-line options every daemon shares, spelled and meaning the same everywhere.

use std::path::PathBuf;

use crate::domain::{Domain, DomainArgs, IpcConfig};
use crate::exit::ConfigProblem;

/// Configuration and domain options of a daemon (planner-service, driver-shim, sim-feeder,
/// pgap-rplidar). Configuration comes in layers: the built-in defaults, then `--config FILE`,
/// then each `--set KEY=VALUE` in order. The options are global: they may follow a subcommand.
#[derive(Debug, Clone, Default, clap::Args)]
#[command(next_help_heading = "Configuration")]
pub struct DaemonArgs {
    /// Configuration file (TOML); keys it leaves out keep their defaults (see --print-default-config)
    #[arg(long, short = 'c', global = true, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Override one configuration key after the file, e.g. --set clock.mode=lockstep (repeatable;
    /// a VALUE that is not valid TOML is taken as a string)
    #[arg(long = "set", global = true, value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Print the default configuration, every key with its unit, range and default, and exit
    #[arg(long, global = true)]
    pub print_default_config: bool,
    /// Validate the configuration (and the files and domain it names) as start-up would, print a
    /// one-paragraph summary, and exit: 0 if valid, 3 if not
    #[arg(long, global = true)]
    pub check_config: bool,
    /// `--domain`, `--ipc-root`.
    #[command(flatten)]
    pub domain: DomainArgs,
}

impl DaemonArgs {
    /// The domain as start-up resolves it ([`DomainArgs::resolve`]: flags, environment, `[ipc]`
    /// of the configuration). A name or root that cannot be used is a configuration error.
    pub fn resolve_domain(&self, config: &IpcConfig) -> Result<Domain, ConfigProblem> {
        self.domain.resolve_domain(config)
    }
}

impl DomainArgs {
    /// [`DomainArgs::resolve`], its error a configuration error (exit code 3).
    pub fn resolve_domain(&self, config: &IpcConfig) -> Result<Domain, ConfigProblem> {
        self.resolve(config).map_err(|e| ConfigProblem(e.to_string()))
    }
}
