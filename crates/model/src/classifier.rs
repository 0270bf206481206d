//! Style classifier (eval issue).
