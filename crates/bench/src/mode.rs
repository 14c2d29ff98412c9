//! What one bench run measures: an RPC shape (unary, stream, batch) against
//! the control service or against the echo floor, or the resident memory.

use std::fmt;

/// The RPC shape a load run drives.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Form {
    /// One `Step` call per step, lockstep per session.
    Unary,
    /// `StepStream`: one request, one response, in order, per step.
    Stream,
    /// `StepBatchStream`: one batch of `--batch-size` sessions per message.
    Batch,
    /// `StepFormation`: `--batch-size` sessions per message, in columns.
    Formation,
}

impl Form {
    pub const ALL: [Form; 4] = [Form::Unary, Form::Stream, Form::Batch, Form::Formation];

    pub fn name(self) -> &'static str {
        match self {
            Form::Unary => "unary",
            Form::Stream => "stream",
            Form::Batch => "batch",
            Form::Formation => "formation",
        }
    }
}

/// One entry of `--mode`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Mode {
    /// The control service, doing real controller steps.
    Control(Form),
    /// The bench's own echo service: same messages and sizes, no control work.
    Echo(Form),
    /// Resident memory of `--sessions` composite sessions.
    Memory,
}

impl Mode {
    /// The name used on the command line and in the JSON records.
    pub fn name(self) -> String {
        match self {
            Mode::Control(form) => form.name().to_string(),
            Mode::Echo(form) => format!("echo-{}", form.name()),
            Mode::Memory => "memory".to_string(),
        }
    }
}

impl fmt::Display for Mode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.name())
    }
}

/// Parses a comma-separated `--mode` list into the runs to do, in order.
///
/// `echo` stands for the echo twin of every control form in the list, run
/// just before that form so that both see the same machine state; alone it
/// means every echo form. `echo-unary`, `echo-stream`, `echo-batch` and `echo-formation`
/// name one twin explicitly. A run named twice is done once.
pub fn parse_modes(list: &str) -> Result<Vec<Mode>, String> {
    let mut tokens = Vec::new();
    for raw in list.split(',') {
        let token = raw.trim();
        if token.is_empty() {
            continue;
        }
        let parsed = match token {
            "unary" => Some(Mode::Control(Form::Unary)),
            "stream" => Some(Mode::Control(Form::Stream)),
            "batch" => Some(Mode::Control(Form::Batch)),
            "formation" => Some(Mode::Control(Form::Formation)),
            "echo-unary" => Some(Mode::Echo(Form::Unary)),
            "echo-stream" => Some(Mode::Echo(Form::Stream)),
            "echo-batch" => Some(Mode::Echo(Form::Batch)),
            "echo-formation" => Some(Mode::Echo(Form::Formation)),
            "memory" => Some(Mode::Memory),
            "echo" => None,
            other => {
                return Err(format!(
                    "--mode: unknown mode {other:?} (expected unary, stream, batch, formation, \
                     echo, echo-unary, echo-stream, echo-batch, echo-formation or memory)"
                ));
            }
        };
        tokens.push(parsed);
    }
    if tokens.is_empty() {
        return Err("--mode: no mode given".to_string());
    }
    let echo_all = tokens.iter().any(Option::is_none);
    let has_control = tokens.iter().any(|t| matches!(t, Some(Mode::Control(_))));
    let mut modes = Vec::new();
    let push = |mode: Mode, modes: &mut Vec<Mode>| {
        if !modes.contains(&mode) {
            modes.push(mode);
        }
    };
    for token in &tokens {
        match token {
            Some(Mode::Control(form)) => {
                if echo_all {
                    push(Mode::Echo(*form), &mut modes);
                }
                push(Mode::Control(*form), &mut modes);
            }
            Some(mode) => push(*mode, &mut modes),
            None if !has_control => {
                for form in Form::ALL {
                    push(Mode::Echo(form), &mut modes);
                }
            }
            None => {}
        }
    }
    Ok(modes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn echo_expands_to_the_twin_of_each_control_form_before_it() {
        let modes = parse_modes("stream,echo,batch").unwrap();
        assert_eq!(
            modes,
            [
                Mode::Echo(Form::Stream),
                Mode::Control(Form::Stream),
                Mode::Echo(Form::Batch),
                Mode::Control(Form::Batch)
            ]
        );
    }

    #[test]
    fn echo_alone_means_every_echo_form() {
        let modes = parse_modes("echo").unwrap();
        assert_eq!(modes, Form::ALL.map(Mode::Echo));
    }

    #[test]
    fn explicit_twins_and_duplicates() {
        let modes = parse_modes("echo-unary, unary,unary,memory").unwrap();
        assert_eq!(
            modes,
            [
                Mode::Echo(Form::Unary),
                Mode::Control(Form::Unary),
                Mode::Memory
            ]
        );
    }

    #[test]
    fn unknown_mode_names_the_flag() {
        let err = parse_modes("stream,fast").unwrap_err();
        assert!(err.contains("--mode") && err.contains("fast"), "{err}");
        assert!(parse_modes(" , ").is_err());
    }
}
