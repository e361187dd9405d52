//! One module per subcommand of `servo`.

pub mod config;
