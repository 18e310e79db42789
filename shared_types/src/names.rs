//! Service names: `<prefix>/<service>`, so tests and two pipelines on one PC never collide.

/// Longest prefix we accept; iceoryx2 service names are bounded and we append suffixes.
pub const MAX_PREFIX_LEN: usize = 64;

/// Checks a prefix or service name: ASCII letters, digits, `_`, `-`, `.`, and `/` between parts.
pub fn validate_name(name: &str) -> Result<(), String> {
    if name.is_empty() {
        return Err("name is empty".into());
    }
    if name.len() > MAX_PREFIX_LEN {
        return Err(format!(
            "name `{name}` is longer than {MAX_PREFIX_LEN} characters"
        ));
    }
    if name.starts_with('/') || name.ends_with('/') || name.contains("//") {
        return Err(format!(
            "name `{name}` must not start or end with `/` or contain `//`"
        ));
    }
    if let Some(c) = name
        .chars()
        .find(|c| !(c.is_ascii_alphanumeric() || "_-./".contains(*c)))
    {
        return Err(format!(
            "name `{name}` contains `{c}`; use letters, digits, `_`, `-`, `.`, `/`"
        ));
    }
    Ok(())
}

/// Builds the full names of a pipeline's services.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ServiceNames {
    prefix: String,
}

impl ServiceNames {
    /// Service names under `prefix`; the error says why a prefix is not a valid name.
    pub fn new(prefix: &str) -> Result<Self, String> {
        validate_name(prefix)?;
        Ok(ServiceNames {
            prefix: prefix.to_string(),
        })
    }

    /// The prefix.
    pub fn prefix(&self) -> &str {
        &self.prefix
    }

    /// The data service of a topic.
    pub fn data(&self, service: &str) -> String {
        format!("{}/{}", self.prefix, service)
    }

    /// The event service that announces a new sample on `service`.
    pub fn sent_event(&self, service: &str) -> String {
        format!("{}/{}/sent", self.prefix, service)
    }

    /// The event service on which consumers acknowledge a sample of `service` (used by
    /// `replay --rate 0` to send the next frame as soon as the first stage took the last).
    pub fn consumed_event(&self, service: &str) -> String {
        format!("{}/{}/consumed", self.prefix, service)
    }

    /// The event service that steps a paused replay.
    pub fn replay_step(&self) -> String {
        format!("{}/replay/step", self.prefix)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names() {
        let n = ServiceNames::new("test_1/a").unwrap();
        assert_eq!(n.data("stereo_frame"), "test_1/a/stereo_frame");
        assert_eq!(n.sent_event("x"), "test_1/a/x/sent");
        assert!(ServiceNames::new("").is_err());
        assert!(ServiceNames::new("a b").unwrap_err().contains('`'));
        assert!(ServiceNames::new("/abs").is_err());
    }
}
