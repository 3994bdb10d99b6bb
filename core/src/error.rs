//! Printing an error with its causes, each once.
//!
//! trepan's errors keep their cause as [`Error::source`] and never repeat it in their own
//! message, so the whole story is the message followed by each source's, joined by ": " (what
//! `anyhow`'s `{:#}` prints in the binary).

use std::error::Error;
use std::fmt;

/// `error` and its causes, outermost first, joined by ": ".
pub fn chain(error: &(dyn Error + 'static)) -> String {
    Chain(error).to_string()
}

/// Displays an error and its causes, outermost first, joined by ": ".
pub struct Chain<'a>(pub &'a (dyn Error + 'static));

impl fmt::Display for Chain<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.0)?;
        let mut cause = self.0.source();
        while let Some(e) = cause {
            write!(f, ": {e}")?;
            cause = e.source();
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, thiserror::Error)]
    #[error("cannot open the model")]
    struct Outer(#[source] std::io::Error);

    #[test]
    fn each_cause_is_printed_once_in_order() {
        let e = Outer(std::io::Error::new(std::io::ErrorKind::NotFound, "gone"));
        assert_eq!(chain(&e), "cannot open the model: gone");
        let lone = std::io::Error::other("alone");
        assert_eq!(chain(&lone), "alone");
    }
}
