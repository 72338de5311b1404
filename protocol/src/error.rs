//! Why a payload was refused: one error type for every decoder, naming the field at fault.
//! A leaf: every codec uses it, and it uses none of them.

use thiserror::Error;

/// Why a payload was refused.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum DecodeError {
    #[error("{schema}: not valid JSON: {detail}")]
    Json { schema: String, detail: String },
    #[error("field `{field}`: {problem}")]
    Field { field: String, problem: String },
    #[error("{schema} version {found} is not supported (this build reads version {supported})")]
    Version {
        schema: &'static str,
        found: u64,
        supported: u32,
    },
    #[error("{schema}: field `{field}`: {problem}")]
    Binary {
        schema: &'static str,
        field: String,
        problem: String,
    },
    #[error("{0} is not accepted by this build of the robot")]
    Unsupported(String),
    #[error("{bytes} bytes is larger than a command may be ({max} bytes)")]
    TooLarge { bytes: usize, max: usize },
}

impl DecodeError {
    pub(crate) fn missing(field: &str) -> Self {
        DecodeError::Field {
            field: field.into(),
            problem: "missing".into(),
        }
    }
}
