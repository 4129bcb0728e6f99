//! The errors every layer returns, at the bottom of the module stack (see the
//! README's layout): [`ScenarioError`] for bad input (a scenario, solver,
//! instance, experiment or replay file, or a command-line option, that does not
//! parse or holds an impossible value; it names the file or option and the
//! field) and [`Error`], a command's failure, which is either bad input or a
//! runtime failure (I/O, a simulation that cannot continue).
//!
//! No layer but the command line (`crate::cli`) turns these into exit codes.

/// An error in a scenario, solver or experiment file, naming the file and field.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    #[error("{file}: cannot read file: {source}")]
    Io {
        file: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{file}: {message}")]
    Parse { file: String, message: String },
    #[error("{file}: field `{field}`: {message}")]
    Invalid {
        file: String,
        field: String,
        message: String,
    },
}

impl ScenarioError {
    pub fn invalid(file: &str, field: &str, message: impl Into<String>) -> Self {
        ScenarioError::Invalid {
            file: file.to_string(),
            field: field.to_string(),
            message: message.into(),
        }
    }
}

/// A command's failure: bad input, or a failure at run time.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A file or option that does not parse or holds an impossible value.
    #[error(transparent)]
    Input(#[from] ScenarioError),
    /// Anything else: unwritable output, a mission that cannot continue, ….
    #[error(transparent)]
    Runtime(#[from] anyhow::Error),
}

impl Error {
    /// Whether the failure is bad input (as opposed to a runtime failure).
    pub fn is_input(&self) -> bool {
        matches!(self, Error::Input(_))
    }
}

/// Refuses a list that must be a set but holds an item twice: the error
/// names `file`, the `field` (an option or a file field) and the repeated
/// item with both positions (0-based). Items are compared by `==`, so the
/// caller passes them parsed (`100%` and `100.0%` are one budget).
///
/// # Errors
/// [`ScenarioError::Invalid`] for the first repeated item.
pub fn check_distinct<T: PartialEq + std::fmt::Display>(
    file: &str,
    field: &str,
    items: &[T],
) -> Result<(), ScenarioError> {
    for (j, b) in items.iter().enumerate() {
        if let Some(i) = items[..j].iter().position(|a| a == b) {
            return Err(ScenarioError::invalid(
                file,
                field,
                format!("lists `{b}` twice (items {i} and {j}): each may appear once"),
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_repeated_item_is_named_with_its_positions() {
        assert!(check_distinct("f", "--x", &[1, 2, 3]).is_ok());
        let e = check_distinct("f", "--x", &[1, 2, 1])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("--x") && e.contains("`1` twice (items 0 and 2)"),
            "{e}"
        );
    }
}
