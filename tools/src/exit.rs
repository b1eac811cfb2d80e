//! Exit codes of `hubo`, as the README gives them: 0 ok, 1 the request failed or was refused,
//! 2 usage or connection error. A command returns [`Refused`] (through `anyhow`) for the middle
//! case, and a channel whose slots are all taken is one too (hubod is there, but cannot take one
//! more client); every other error is usage or connection.

use std::process::ExitCode;

/// A request that was understood and could be delivered, but failed: hubod (or its limits, which
/// the CLI checks against its state) refused it, or it did not complete in time. Exit code 1.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct Refused(pub String);

/// Returns early with a [`Refused`] error: `refuse!("REB = {v} is outside its limits")`.
#[macro_export]
macro_rules! refuse {
    ($($arg:tt)*) => {
        return Err($crate::exit::Refused(format!($($arg)*)).into())
    };
}

/// The exit code for a command's result; prints the error (`hubo: ...`) unless it is a closed
/// pipe (output piped into `head`: not an error, as ripgrep treats it).
pub fn report(result: anyhow::Result<ExitCode>) -> ExitCode {
    let e = match result {
        Ok(code) => return code,
        Err(e) => e,
    };
    let broken_pipe = e.chain().any(|c| {
        c.downcast_ref::<std::io::Error>()
            .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
    });
    if broken_pipe {
        return ExitCode::SUCCESS;
    }
    eprintln!("hubo: {e:#}");
    let refused = |c: &(dyn std::error::Error + 'static)| {
        c.is::<Refused>()
            || c.downcast_ref::<hubo_ipc::IpcError>()
                .is_some_and(|e| matches!(e, hubo_ipc::IpcError::ChannelFull { .. }))
    };
    if e.chain().any(refused) {
        ExitCode::from(1)
    } else {
        ExitCode::from(2)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn refused_at(v: f64) -> anyhow::Result<ExitCode> {
        refuse!("REB = {v} is outside its limits")
    }

    #[test]
    fn refusals_exit_1_and_everything_else_2() {
        use anyhow::Context;
        assert_eq!(report(refused_at(-3.0)), ExitCode::from(1));
        // Context on top of a refusal keeps it a refusal.
        assert_eq!(report(refused_at(-3.0).context("pose")), ExitCode::from(1));
        assert_eq!(
            report(Err(anyhow::anyhow!("no hubod is running"))),
            ExitCode::from(2)
        );
        assert_eq!(report(Ok(ExitCode::SUCCESS)), ExitCode::SUCCESS);
        let pipe = std::io::Error::from(std::io::ErrorKind::BrokenPipe);
        assert_eq!(report(Err(anyhow::Error::from(pipe))), ExitCode::SUCCESS);
    }
}
