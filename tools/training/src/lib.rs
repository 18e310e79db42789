//! regrasp training: what `regrasp train` runs, kept out of the stage crates.
