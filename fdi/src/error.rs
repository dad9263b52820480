//! Errors of the application, with their exit codes.

use fdi_traits::FdiError;

/// What can go wrong in the `fdi` application.
///
/// Exit codes follow clap's convention: 2 for bad usage, configuration or input (the user can fix
/// it), 1 for a failure while running.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum AppError {
    /// A scenario file that does not parse (syntax, wrong type, unknown key).
    #[error("{file}: line {line}, column {column}: {message}")]
    Config {
        /// The file.
        file: String,
        /// 1-based line (0 if unknown).
        line: usize,
        /// 1-based column (0 if unknown).
        column: usize,
        /// The parser's message (names the key).
        message: String,
    },
    /// A scenario value out of its allowed range.
    #[error("{file}: `{key}` {reason}")]
    ConfigValue {
        /// The file.
        file: String,
        /// Dotted key, e.g. `run.dt`.
        key: String,
        /// What was wrong and what is allowed.
        reason: String,
    },
    /// A scenario whose loop is unstable (or has no stability check) at its dt: a
    /// [`AppError::ConfigValue`] that studies over dt can tell apart ("not applicable here").
    #[error("{file}: `{key}` {reason}")]
    UnstableLoop {
        /// The file.
        file: String,
        /// Dotted key, e.g. `plant.mlv.controller`.
        key: String,
        /// What was wrong and what to change.
        reason: String,
    },
    /// Bad input data (CSV, arguments that name data).
    #[error("{file}: {message}")]
    Input {
        /// The file.
        file: String,
        /// What was wrong, where (line, column) and what is allowed.
        message: String,
    },
    /// Bad command-line usage not caught by clap.
    #[error("{0}")]
    Usage(String),
    /// A library error while building or running the pipeline.
    #[error(transparent)]
    Fdi(#[from] FdiError),
    /// An I/O failure while writing outputs.
    #[error("{path}: {source}")]
    Io {
        /// The path.
        path: String,
        /// The cause.
        source: std::io::Error,
    },
    /// A failure while drawing a figure.
    #[error("figure {path}: {message}")]
    Plot {
        /// The figure's path.
        path: String,
        /// The cause.
        message: String,
    },
    /// A calibration that could not produce a region (e.g. no statistic was collected because the
    /// reference window does not end before the run does).
    #[error("calibration of `{test}`: {message}")]
    Calibration {
        /// The residual test.
        test: String,
        /// What went wrong.
        message: String,
    },
    /// A failure inside one simulated run, with the run it happened in.
    #[error("run {run} ({kind}, master seed {seed}, generator stream {stream}): {source}")]
    InRun {
        /// Run index.
        run: u64,
        /// `fault`, `null` or `calibration`.
        kind: &'static str,
        /// The study's master seed (`run.seed` or `--seed`).
        seed: u64,
        /// The run's ChaCha8 stream ([`crate::sim::stream`]).
        stream: u64,
        /// The failure.
        source: Box<AppError>,
    },
    /// A numerical failure of the detector that the configured values cause (the estimator's
    /// scales do not fit the signals): exit code 2, with the keys to check.
    #[error("{source}; {hint}")]
    NumericalInput {
        /// The library's failure (names the sample).
        source: FdiError,
        /// What to check, with the scenario keys.
        hint: String,
    },
    /// A broken invariant of fdi itself (please report it).
    #[error("internal error (please report): {0}")]
    Internal(String),
}

/// Longest quoted value or word a message echoes whole; a longer one is cut to this many characters
/// and `… (N bytes)`.
pub const ECHO_LIMIT: usize = 200;

/// `msg` with every backtick-quoted value and every word longer than [`ECHO_LIMIT`] characters cut
/// (a 50 MB string value is not echoed to stderr).
pub fn shorten(msg: &str) -> String {
    let cut = |s: &str| -> String {
        if s.chars().count() <= ECHO_LIMIT {
            s.to_string()
        } else {
            let head: String = s.chars().take(ECHO_LIMIT).collect();
            format!("{head}… ({} bytes)", s.len())
        }
    };
    msg.split('`')
        .enumerate()
        .map(|(i, part)| {
            if i % 2 == 1 {
                cut(part)
            } else {
                let mut out = String::with_capacity(part.len().min(4 * ECHO_LIMIT));
                let mut rest = part;
                while let Some(j) = rest.find(|c: char| !c.is_whitespace()) {
                    out.push_str(&rest[..j]);
                    rest = &rest[j..];
                    let end = rest.find(char::is_whitespace).unwrap_or(rest.len());
                    out.push_str(&cut(&rest[..end]));
                    rest = &rest[end..];
                }
                out.push_str(rest);
                out
            }
        })
        .collect::<Vec<_>>()
        .join("`")
}

impl AppError {
    /// Exit code: 2 for usage/config/input, 1 for runtime failures.
    pub fn exit_code(&self) -> i32 {
        match self {
            AppError::Config { .. }
            | AppError::ConfigValue { .. }
            | AppError::UnstableLoop { .. }
            | AppError::Input { .. }
            | AppError::Usage(_) => 2,
            AppError::Fdi(FdiError::InvalidConfig { .. }) => 2,
            AppError::Calibration { .. } | AppError::NumericalInput { .. } => 2,
            AppError::InRun { source, .. } => source.exit_code(),
            AppError::Fdi(_)
            | AppError::Io { .. }
            | AppError::Plot { .. }
            | AppError::Internal(_) => 1,
        }
    }

    /// This error, as it happened in run `run` of `kind` under master seed `seed`.
    pub fn in_run(self, run: u64, kind: crate::sim::RunKind, seed: u64) -> AppError {
        match self {
            e @ AppError::InRun { .. } => e,
            e => AppError::InRun {
                run,
                kind: kind.name(),
                seed,
                stream: crate::sim::stream(run, kind),
                source: Box::new(e),
            },
        }
    }

    /// A detector failure caused by the configured values (a covariance that loses positive
    /// definiteness, a non-finite or diverging quantity) as [`AppError::NumericalInput`] with
    /// `hint`; any other error unchanged.
    pub fn numerical_input(self, hint: impl FnOnce() -> String) -> AppError {
        match self {
            AppError::Fdi(
                e @ (FdiError::NonFinite { .. }
                | FdiError::Diverged { .. }
                | FdiError::NotPositiveDefinite { .. }),
            ) => AppError::NumericalInput {
                source: e,
                hint: hint(),
            },
            e => e,
        }
    }

    /// Wraps an I/O error with its path.
    pub fn io(path: impl AsRef<std::path::Path>, source: std::io::Error) -> Self {
        AppError::Io {
            path: path.as_ref().display().to_string(),
            source,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_run_error_names_the_run_and_its_seed() {
        let e = AppError::Internal("x".into()).in_run(17, crate::sim::RunKind::Fault, 42);
        let m = e.to_string();
        assert!(m.contains("run 17") && m.contains("master seed 42"), "{m}");
        // Run 17 of the fault kind is generator stream 3·17 + 0 (crate::sim::stream).
        assert!(m.contains("stream 51"), "{m}");
        // Wrapping twice keeps the innermost run.
        let again = e.in_run(3, crate::sim::RunKind::Null, 1).to_string();
        assert_eq!(again, m);
    }

    #[test]
    fn long_values_are_cut_in_messages() {
        let long = "a".repeat(1000);
        let m = shorten(&format!(
            "key `plant.kind`: `{long}` is not registered; {long}"
        ));
        assert!(m.contains("key `plant.kind`"), "{m}");
        assert_eq!(m.matches("… (1000 bytes)").count(), 2, "{m}");
        assert!(m.len() < 600, "{}", m.len());
        let short = "run.dt must be > 0, got `-1`";
        assert_eq!(shorten(short), short);
    }
}
